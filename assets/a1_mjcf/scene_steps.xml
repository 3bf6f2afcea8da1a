<!--
  Unitree A1 (MJX, feet-only contacts) on a flat floor with a run of 10 box steps across the walking
  direction +x: step_0 ... step_9, each 0.2 m long in x, 0.04 m high and
  3.0 m across, separated by equally long gaps of floor, the first starting at
  x = 0.5 m. These are defaults: the domain randomizer rewrites geom_pos / geom_size of the
  step geoms per environment with vian_jax.robot.model.step_geometry (paper Table I: height
  [0.02, 0.06] m, width [0.18, 0.23] m). Boxes, not a height field (MJX 3.17 hfield contacts are off
  by centimetres). The steps are floor-like: contype 1, conaffinity 0, priority 1, condim 3.
  max_contact_points (MJX only; the C engine ignores it): MJX keeps the 8 contact slots of smallest
  distance of the 44 candidate pairs (4 feet x (floor + 10 steps)) after its collision pass. A foot
  touches at most the floor and one step at once (floor gaps >= 0.18 m, foot radius 0.02 m), so
  every touching pair is kept, and the solver works on 8 contacts instead of 44
  (experiments/steps_contacts.py measures the speed and the unchanged trajectories).
-->
<mujoco model="a1 scene_steps">
  <include file="a1.xml"/>
  <include file="arena.xml"/>
  <statistic center="0.8 0 0.15" extent="1.5"/>

  <custom>
    <numeric name="max_contact_points" data="8"/>
  </custom>

  <default>
    <default class="step">
      <geom type="box" contype="1" conaffinity="0" priority="1" condim="3" friction="0.8 0.02 0.01"
            material="step"/>
    </default>
  </default>

  <worldbody>
    <geom name="step_0" class="step" pos="0.6 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_1" class="step" pos="1 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_2" class="step" pos="1.4 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_3" class="step" pos="1.8 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_4" class="step" pos="2.2 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_5" class="step" pos="2.6 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_6" class="step" pos="3 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_7" class="step" pos="3.4 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_8" class="step" pos="3.8 0 0.02" size="0.1 1.5 0.02"/>
    <geom name="step_9" class="step" pos="4.2 0 0.02" size="0.1 1.5 0.02"/>
  </worldbody>

  <keyframe>
    <key name="home"
         qpos="0 0 0.268644 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
