<!--
  Unitree A1 for MJX (vian_jax): feet-only contacts, primitive geoms only.
  The robot's body shapes are visual only (group 2, contype = conaffinity = 0); the four foot spheres
  (conaffinity 1) are its only collision geoms. Physics: 5 ms step, control every 4 steps (50 Hz),
  one solver iteration with 5 line-search iterations, Euler damping off (see docs/model.md for the
  standing measurements behind these settings).
-->
<mujoco model="a1">
  <option timestep="0.005" iterations="1" ls_iterations="5">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="shape">
      <geom group="2" contype="0" conaffinity="0" rgba="0.35 0.35 0.38 1"/>
    </default>
  </default>

  <include file="a1_body.xml"/>
</mujoco>
