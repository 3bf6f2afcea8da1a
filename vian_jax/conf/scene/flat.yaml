# @package _global_
# Flat ground, feet-only contacts (assets/a1_mjcf/scene.xml): `scene=flat`, the backflip's default.
env:
  scene: flat
