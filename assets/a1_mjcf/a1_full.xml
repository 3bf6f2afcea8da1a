<!--
  Unitree A1, full-collision variant for checking policies in the MuJoCo C engine (CPU).
  Same tree, inertias, joints, actuators and sensors as a1.xml (both include a1_body.xml); here the
  trunk box, hip cylinders and thigh/calf capsules also collide with the ground (conaffinity 1,
  contype 0: they touch floor-like geoms of contype 1 but never each other), and the solver runs
  MuJoCo's default iteration counts. Same 5 ms step and Euler-damping setting as the MJX model so
  the two integrate the same dynamics.
-->
<mujoco model="a1_full">
  <option timestep="0.005">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="shape">
      <geom group="3" contype="0" conaffinity="1" condim="3" rgba="0.35 0.35 0.38 1"/>
    </default>
  </default>

  <include file="a1_body.xml"/>
</mujoco>
