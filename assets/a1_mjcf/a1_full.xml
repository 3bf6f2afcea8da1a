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

  <!-- What the robot's SDK reads, for the deployed controller in the C engine (vian_jax.sim2sim):
       joint encoders (position, velocity) in JOINT_NAMES order; the IMU's orientation and gyro are in
       a1_body.xml; imu_pos stands in for the lateral odometry of the heading command. -->
  <sensor>
    <jointpos name="FR_hip_pos" joint="FR_hip_joint"/>
    <jointpos name="FR_thigh_pos" joint="FR_thigh_joint"/>
    <jointpos name="FR_calf_pos" joint="FR_calf_joint"/>
    <jointpos name="FL_hip_pos" joint="FL_hip_joint"/>
    <jointpos name="FL_thigh_pos" joint="FL_thigh_joint"/>
    <jointpos name="FL_calf_pos" joint="FL_calf_joint"/>
    <jointpos name="RR_hip_pos" joint="RR_hip_joint"/>
    <jointpos name="RR_thigh_pos" joint="RR_thigh_joint"/>
    <jointpos name="RR_calf_pos" joint="RR_calf_joint"/>
    <jointpos name="RL_hip_pos" joint="RL_hip_joint"/>
    <jointpos name="RL_thigh_pos" joint="RL_thigh_joint"/>
    <jointpos name="RL_calf_pos" joint="RL_calf_joint"/>
    <jointvel name="FR_hip_vel" joint="FR_hip_joint"/>
    <jointvel name="FR_thigh_vel" joint="FR_thigh_joint"/>
    <jointvel name="FR_calf_vel" joint="FR_calf_joint"/>
    <jointvel name="FL_hip_vel" joint="FL_hip_joint"/>
    <jointvel name="FL_thigh_vel" joint="FL_thigh_joint"/>
    <jointvel name="FL_calf_vel" joint="FL_calf_joint"/>
    <jointvel name="RR_hip_vel" joint="RR_hip_joint"/>
    <jointvel name="RR_thigh_vel" joint="RR_thigh_joint"/>
    <jointvel name="RR_calf_vel" joint="RR_calf_joint"/>
    <jointvel name="RL_hip_vel" joint="RL_hip_joint"/>
    <jointvel name="RL_thigh_vel" joint="RL_thigh_joint"/>
    <jointvel name="RL_calf_vel" joint="RL_calf_joint"/>
    <framepos name="imu_pos" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
