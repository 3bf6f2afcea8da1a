# @package _global_
# Table I's box steps across +x (assets/a1_mjcf/scene_steps.xml): `scene=steps`, the gaits' default;
# their heights and widths are randomized where env.randomization.terrain_steps is true or null.
# Its record (the models it builds): vian_jax/sim/robot/scenes.py SCENES.
env:
  scene: steps
