"""Unitree A1 constants shared by the MJCF model, the kinematics and the environment.

Numbers come from docs/model.md ("The A1's numbers") and match assets/a1_mjcf/a1_body.xml (tests check that
the compiled model agrees with them). Units: metres, radians, seconds, kilograms, newton metres.
Legs are always in the vendor's order FR, FL, RR, RL; joints per leg (hip abduction, thigh, calf).
"""

from __future__ import annotations

import numpy as np

from vian_jax import ASSETS_DIR

# --- files -------------------------------------------------------------------------------------
#: MJX scene: feet-only contacts on a flat floor, keyframe "home".
SCENE_XML = ASSETS_DIR / "scene.xml"
#: Full-collision scene for checking policies in the MuJoCo C engine.
SCENE_FULL_XML = ASSETS_DIR / "scene_full.xml"
#: MJX scene with a run of box steps ("step_0" ... "step_{NUM_STEPS-1}") across +x.
SCENE_STEPS_XML = ASSETS_DIR / "scene_steps.xml"
#: The robot alone (MJX variant) and its full-collision variant, for inclusion in other scenes.
A1_XML = ASSETS_DIR / "a1.xml"
A1_FULL_XML = ASSETS_DIR / "a1_full.xml"

# --- names -------------------------------------------------------------------------------------
LEG_NAMES: tuple[str, ...] = ("FR", "FL", "RR", "RL")
#: Joint suffixes in per-leg order: hip abduction (axis x), hip flexion "thigh" (y), knee "calf" (y).
JOINT_KINDS: tuple[str, ...] = ("hip", "thigh", "calf")
#: The 12 actuated joints in qpos/actuator order.
JOINT_NAMES: tuple[str, ...] = tuple(f"{leg}_{k}_joint" for leg in LEG_NAMES for k in JOINT_KINDS)
#: The 12 position actuators, same order as JOINT_NAMES.
ACTUATOR_NAMES: tuple[str, ...] = tuple(f"{leg}_{k}" for leg in LEG_NAMES for k in JOINT_KINDS)
ROOT_BODY = "trunk"
ROOT_JOINT = "trunk"
TRUNK_GEOM = "trunk_box"
FEET_GEOMS: tuple[str, ...] = tuple(f"{leg}_foot" for leg in LEG_NAMES)
FEET_SITES: tuple[str, ...] = tuple(f"{leg}_foot_site" for leg in LEG_NAMES)
FLOOR_GEOM = "floor"
IMU_SITE = "imu"
HOME_KEYFRAME = "home"

# sensor names (all on the IMU site at the trunk origin unless said otherwise)
ORIENTATION_SENSOR = "orientation"  #: framequat, world <- trunk, (w, x, y, z)
GYRO_SENSOR = "gyro"  #: angular velocity in the trunk frame [rad/s]
ACCELEROMETER_SENSOR = "accelerometer"  #: proper acceleration in the trunk frame [m/s^2]
LOCAL_LINVEL_SENSOR = "local_linvel"  #: velocimeter: linear velocity in the trunk frame [m/s]
GLOBAL_LINVEL_SENSOR = "global_linvel"  #: framelinvel: linear velocity in the world frame [m/s]
GLOBAL_ANGVEL_SENSOR = "global_angvel"  #: frameangvel: angular velocity in the world frame [rad/s]
#: framepos of each foot site (world frame), FR, FL, RR, RL.
FEET_POS_SENSORS: tuple[str, ...] = tuple(f"{leg}_foot_pos" for leg in LEG_NAMES)

# --- timing ------------------------------------------------------------------------------------
#: physics step [s]; 5 ms since commit 8e3d1b0, 4 ms before (docs/PERF.md: 1.25x the env steps/s of 4 ms, same success)
SIM_DT = 0.005
N_SUBSTEPS = 4  #: physics steps per control step
CTRL_DT = SIM_DT * N_SUBSTEPS  #: control period [s] (50 Hz)

# --- geometry ----------------------------------------------------------------------------------
#: Trunk origin -> hip (abduction) joint, per leg [m], shape (4, 3).
HIP_OFFSETS = np.array(
    [[0.183, -0.047, 0.0], [0.183, 0.047, 0.0], [-0.183, -0.047, 0.0], [-0.183, 0.047, 0.0]]
)
#: Lateral side of each leg: -1 right, +1 left, shape (4,).
LEG_SIDES = np.array([-1.0, 1.0, -1.0, 1.0])
HIP_LENGTH = 0.08505  #: |hip -> thigh joint| along y [m]
#: Hip -> thigh (hip flexion) joint per leg [m], shape (4, 3): (0, +-0.08505, 0), + on left legs.
THIGH_OFFSET = np.stack([np.zeros(4), LEG_SIDES * HIP_LENGTH, np.zeros(4)], axis=-1)
L_THIGH = 0.2  #: thigh -> knee [m]
L_CALF = 0.2  #: knee -> foot centre [m]
FOOT_RADIUS = 0.02  #: foot sphere [m]
TOTAL_MASS = 12.453  #: sum of the body masses [kg]

# --- joints and motors -------------------------------------------------------------------------
_LOWER_LEG = np.array([-0.802851, -1.0472, -2.69653])
_UPPER_LEG = np.array([0.802851, 4.18879, -0.916298])
JOINT_LOWER = np.tile(_LOWER_LEG, 4)  #: lower joint limits, JOINT_NAMES order [rad]
JOINT_UPPER = np.tile(_UPPER_LEG, 4)  #: upper joint limits, JOINT_NAMES order [rad]
NOMINAL_JOINTS = np.tile(np.array([0.0, 0.9, -1.8]), 4)  #: standing pose [rad]
#: Trunk height of the nominal pose with the feet touching the ground (geometric, from FK):
#: 2 * 0.2 * cos(0.9) + FOOT_RADIUS. Standing under gravity it settles lower (docs/model.md).
NOMINAL_HEIGHT = 0.268644
KP = 100.0  #: position-actuator stiffness [N m/rad]
#: Derivative gains = joint damping per joint [N m s/rad]: 1 abduction, 2 thigh and calf.
KD = np.tile(np.array([1.0, 2.0, 2.0]), 4)
TORQUE_LIMIT = 33.5  #: motor torque limit [N m]
ARMATURE = 0.01  #: reflected rotor inertia per joint [kg m^2]
FRICTIONLOSS = 0.2  #: dry joint friction [N m]
FOOT_FRICTION = 0.8  #: sliding friction of feet and terrain

# --- terrain steps -----------------------------------------------------------------------------
NUM_STEPS = 10  #: box steps in scene_steps.xml
STEP_GEOMS: tuple[str, ...] = tuple(f"step_{i}" for i in range(NUM_STEPS))
STEP_HALF_LENGTH_Y = 1.5  #: half extent of each step across the walking direction [m]
STEP_HEIGHT_RANGE = (0.02, 0.06)  #: paper Table I [m]
STEP_WIDTH_RANGE = (0.18, 0.23)  #: paper Table I [m]
STEP_DEFAULT_HEIGHT = 0.04  #: step height written in scene_steps.xml [m]
STEP_DEFAULT_WIDTH = 0.2  #: step width (along x) in scene_steps.xml [m]
STEP_DEFAULT_START_X = 0.5  #: near edge of step_0 in scene_steps.xml [m]
