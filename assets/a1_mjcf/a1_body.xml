<!--
  Unitree A1 kinematic tree, inertias, joints, position actuators and sensors, written for vian_jax
  from the facts in docs/model.md. Not loadable on its own: include it from a1.xml
  (MJX, feet-only contacts) or a1_full.xml (full collision), which define the default class "shape"
  (trunk box, hip cylinders, thigh/calf capsules) and the physics options.
  Joint and actuator order: FR, FL, RR, RL, each (hip abduction, thigh, calf).
-->
<mujoco>
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="a1">
      <geom contype="0" conaffinity="0" condim="3"/>
      <!-- joint damping doubles as the PD derivative gain kd [N m s/rad] -->
      <joint damping="2" armature="0.01" frictionloss="0.2"/>
      <!-- kp [N m/rad]; torque limit 33.5 N m -->
      <position kp="100" forcerange="-33.5 33.5"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.802851 0.802851" damping="1"/>
        <position ctrlrange="-0.802851 0.802851"/>
      </default>
      <default class="hip">
        <joint axis="0 1 0" range="-1.0472 4.18879"/>
        <position ctrlrange="-1.0472 4.18879"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.69653 -0.916298"/>
        <position ctrlrange="-2.69653 -0.916298"/>
      </default>
      <!-- the only robot geoms that touch the ground in every variant -->
      <default class="foot">
        <geom type="sphere" size="0.02" pos="0 0 -0.2" contype="0" conaffinity="1" condim="3"
              friction="0.8 0.02 0.01" group="3" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="foot_site">
        <site type="sphere" size="0.005" pos="0 0 -0.2" group="4"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.268644" childclass="a1">
      <freejoint name="trunk"/>
      <inertial pos="0 0.0041 -0.0005" mass="4.713"
                fullinertia="0.0158533 0.0377999 0.0456542 -3.66e-05 -6.11e-05 -2.75e-05"/>
      <geom name="trunk_box" class="shape" type="box" size="0.125 0.04 0.057"/>
      <site name="imu" pos="0 0 0" size="0.01" group="4"/>
      <camera name="track" mode="trackcom" pos="0 -1.2 0.3" xyaxes="1 0 0 0 0.3 1"/>
      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom name="FR_hip_cylinder" class="shape" type="cylinder" size="0.04 0.02" quat="0.707107 0.707107 0 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom name="FR_thigh_capsule" class="shape" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom name="FR_calf_capsule" class="shape" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot_site" class="foot_site"/>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom name="FL_hip_cylinder" class="shape" type="cylinder" size="0.04 0.02" quat="0.707107 0.707107 0 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom name="FL_thigh_capsule" class="shape" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom name="FL_calf_capsule" class="shape" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot_site" class="foot_site"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom name="RR_hip_cylinder" class="shape" type="cylinder" size="0.04 0.02" quat="0.707107 0.707107 0 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom name="RR_thigh_capsule" class="shape" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom name="RR_calf_capsule" class="shape" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot_site" class="foot_site"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" mass="0.696" diaginertia="0.000807752 0.00055293 0.000468983"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom name="RL_hip_cylinder" class="shape" type="cylinder" size="0.04 0.02" quat="0.707107 0.707107 0 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" diaginertia="0.00555739 0.00513936 0.00133944"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom name="RL_thigh_capsule" class="shape" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.2"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.00472659 0 -0.131975" mass="0.226" diaginertia="0.00340344 0.00339393 3.54834e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom name="RL_calf_capsule" class="shape" type="capsule" size="0.01" fromto="0 0 0 0 0 -0.2"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot_site" class="foot_site"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <sensor>
    <framequat name="orientation" objtype="site" objname="imu"/>
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accelerometer" site="imu"/>
    <velocimeter name="local_linvel" site="imu"/>
    <framelinvel name="global_linvel" objtype="site" objname="imu"/>
    <frameangvel name="global_angvel" objtype="site" objname="imu"/>
    <framepos name="FR_foot_pos" objtype="site" objname="FR_foot_site"/>
    <framepos name="FL_foot_pos" objtype="site" objname="FL_foot_site"/>
    <framepos name="RR_foot_pos" objtype="site" objname="RR_foot_site"/>
    <framepos name="RL_foot_pos" objtype="site" objname="RL_foot_site"/>
  </sensor>
</mujoco>
