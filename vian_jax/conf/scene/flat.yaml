# @package _global_
# Flat ground, feet-only contacts (assets/a1_mjcf/scene.xml): `scene=flat`, the backflip's default.
# Its record (the models it builds): vian_jax/sim/robot/scenes.py SCENES.
env:
  scene: flat
