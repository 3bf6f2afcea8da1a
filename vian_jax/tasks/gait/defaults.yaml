# Hydra defaults of task=gait, at the top level of the run config (vian_jax.tasks.register_defaults);
# its clip is the gait group's (gait=horse, gait=dog), its ground its env config's scene default.
task: gait
