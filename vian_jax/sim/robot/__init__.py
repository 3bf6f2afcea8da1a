"""The simulated Unitree A1: MJCF loading (:mod:`.model`), the scenes a run trains on (:mod:`.scenes`,
the one list of ``env.scene`` names), constants (:mod:`.constants`) and analytic leg kinematics
(:mod:`.kinematics`)."""

from vian_jax.sim.robot import constants
from vian_jax.sim.robot.kinematics import feet_fk, feet_ik, leg_fk, leg_ik
from vian_jax.sim.robot.model import load_mjx, load_model

__all__ = ["constants", "feet_fk", "feet_ik", "leg_fk", "leg_ik", "load_mjx", "load_model"]
