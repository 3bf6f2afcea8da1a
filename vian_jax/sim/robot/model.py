"""Loading the A1 scenes (MuJoCo and MJX) and the geometry of the terrain steps.

The low-level loaders: the MJCF files by variant. The grounds a run trains on (``env.scene``) are
the records of :mod:`vian_jax.sim.robot.scenes`, which build their models with these.

Variants:
    ``"flat"``: assets/a1_mjcf/scene.xml, feet-only contacts, MJX-tuned (training on flat ground).
    ``"full"``: assets/a1_mjcf/scene_full.xml, trunk/hip/thigh/calf also collide (C engine checks).
    ``"steps"``: assets/a1_mjcf/scene_steps.xml, the flat scene plus ``NUM_STEPS`` box steps
    (``step_0`` ...) across +x (the gaits' training scene by default); with ``num_steps`` another
    count is built from scene.xml via MjSpec.

Steps are randomized per environment by writing ``model.geom_pos`` / ``model.geom_size`` of the
step geoms (ids from :func:`step_geom_ids`) with the output of :func:`step_geometry`.

The steps scenes carry MJX's ``max_contact_points`` = :data:`STEPS_MAX_CONTACTS`: MJX then keeps
only the contact slots of smallest distance (every touching one: a foot meets the floor and at
most one step at a time) instead of one slot per foot x terrain pair, 44 with 10 steps, which
made the constraint solver five times larger than on flat ground (experiments/steps_contacts.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from vian_jax.sim.robot import constants as c

Variant = Literal["flat", "full", "steps"]
#: Contact slots MJX keeps in the steps scenes (custom numeric ``max_contact_points``): 4 feet x (the
#: floor + one step); a foot sphere cannot reach two steps, the floor gaps being >= 2 foot radii.
STEPS_MAX_CONTACTS = 8
#: The MJCF file of each variant.
_FILES = {"flat": c.SCENE_XML, "full": c.SCENE_FULL_XML, "steps": c.SCENE_STEPS_XML}
#: The variants that are box steps on another file, with that file (``num_steps`` builds them with MjSpec).
_STEPS_ON = {"steps": c.SCENE_XML}


def compile_file(path: Path) -> mujoco.MjModel:
    """Compiles the MJCF file ``path``; FileNotFoundError naming it if it is missing."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"vian_jax/sim/robot/model.py: scene file {path} is missing")
    return mujoco.MjModel.from_xml_path(str(path))


def load_model(variant: Variant = "flat", num_steps: int | None = None) -> mujoco.MjModel:
    """Compiles one of the A1 scenes' MJCF files (a run's ground: :func:`vian_jax.sim.robot.scenes.get`).

    Args:
        variant: ``"flat"``, ``"full"`` or ``"steps"`` (see the module docstring).
        num_steps: only for ``"steps"``: number of step boxes; ``None`` loads scene_steps.xml
            (``constants.NUM_STEPS`` boxes), another count builds the scene with MjSpec.

    Returns:
        The compiled ``mujoco.MjModel``.
    """
    if variant not in _FILES:
        raise ValueError(f"load_model: variant must be one of {sorted(_FILES)}, got {variant!r}")
    if num_steps is not None:
        if variant not in _STEPS_ON:
            raise ValueError(f"load_model: num_steps applies to variant {' or '.join(map(repr, _STEPS_ON))} only,"
                             f" got {variant!r}")
        return steps_spec(num_steps, scene_xml=_STEPS_ON[variant]).compile()
    return compile_file(_FILES[variant])


def load_mjx(variant: Variant = "flat", num_steps: int | None = None):
    """Compiles a scene and puts it on the default JAX device.

    Args:
        variant: as for :func:`load_model`; ``"full"`` works but is meant for the C engine.
        num_steps: as for :func:`load_model`.

    Returns:
        ``(mj_model, mjx_model)``.
    """
    from mujoco import mjx

    mj_model = load_model(variant, num_steps)
    return mj_model, mjx.put_model(mj_model)


def step_geometry(
    heights: jax.Array,
    widths: jax.Array,
    start_x: float | jax.Array,
    gaps: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """Positions and half-sizes of a run of box steps standing on the floor along +x.

    Step ``i`` is a box ``widths[i]`` long in x, ``heights[i]`` high and ``2 * STEP_HALF_LENGTH_Y``
    across, standing on the floor (z from 0 to ``heights[i]``). Its near edge lies at
    ``start_x + sum_{j<i} (widths[j] + gaps[j])``: steps alternate with flat gaps of floor,
    ``gaps`` defaulting to ``widths`` (as long a gap as the step before it).

    Args:
        heights: (K,) step heights [m], > 0 (paper Table I: [0.02, 0.06]).
        widths: (K,) step widths along x [m] (paper Table I: [0.18, 0.23]).
        start_x: x of the near edge of the first step [m].
        gaps: (K,) flat floor after each step [m]; ``None`` means ``widths``.

    Returns:
        ``(geom_pos, geom_size)``, each (K, 3), to write into the rows of the step geoms.
    """
    heights = jnp.asarray(heights)
    widths = jnp.asarray(widths)
    gaps = widths if gaps is None else jnp.asarray(gaps)
    pitch = widths + gaps
    near_edge = start_x + jnp.cumsum(pitch) - pitch
    pos = jnp.stack([near_edge + 0.5 * widths, jnp.zeros_like(widths), 0.5 * heights], axis=-1)
    size = jnp.stack(
        [0.5 * widths, jnp.full_like(widths, c.STEP_HALF_LENGTH_Y), 0.5 * heights], axis=-1
    )
    return pos, size


def box_rbound(geom_size: jax.Array) -> jax.Array:
    """Bounding-sphere radius of boxes with half-sizes ``geom_size`` (..., 3).

    MJX needs it only when the ``max_geom_pairs`` custom numeric turns its broadphase on; the C
    engine uses ``geom_rbound`` (and ``geom_aabb``) in every collision pass, so write it together
    with ``geom_size`` when resizing boxes in an ``MjModel``.
    """
    return jnp.linalg.norm(jnp.asarray(geom_size), axis=-1)


def step_geom_ids(model: mujoco.MjModel) -> np.ndarray:
    """Geom ids of ``step_0``, ``step_1``, ... in ``model`` (in order), as an int array."""
    ids = []
    while (gid := mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"step_{len(ids)}")) >= 0:
        ids.append(gid)
    return np.asarray(ids, dtype=np.int32)


def set_steps(
    model: mujoco.MjModel,
    heights: np.ndarray,
    widths: np.ndarray,
    start_x: float,
    gaps: np.ndarray | None = None,
) -> None:
    """Resizes and moves the step geoms of a C-engine ``MjModel`` in place.

    Writes ``geom_pos``, ``geom_size``, ``geom_rbound``, ``geom_aabb`` and refits the world body's
    bounding-volume tree (``bvh_aabb``), all of which the C engine's collision passes read. In MJX
    writing ``geom_pos`` and ``geom_size`` is enough.
    """
    ids = step_geom_ids(model)
    if len(ids) != len(heights) or len(ids) != len(widths):
        raise ValueError(
            f"set_steps: model has {len(ids)} step geoms, got {len(heights)} heights and {len(widths)} widths"
        )
    pos, size = (np.asarray(a) for a in step_geometry(heights, widths, start_x, gaps))
    model.geom_pos[ids] = pos
    model.geom_size[ids] = size
    model.geom_rbound[ids] = np.linalg.norm(size, axis=-1)
    model.geom_aabb[ids] = np.concatenate([np.zeros_like(size), size], axis=-1)
    _refit_world_bvh(model)


def _refit_world_bvh(model: mujoco.MjModel) -> None:
    """Recomputes the bounding boxes of the world body's BVH after its geoms moved or resized.

    The C engine's mid-phase culls geom pairs with the static tree in ``bvh_aabb`` built at compile
    time; without this refit a step made higher than it was compiled is missed until the foot sinks
    into the stale box (measured: 3 mm extra penetration and a robot sliding off a 5 cm step). The
    tree's topology is kept; every leaf gets its geom's world AABB and every inner node the union of
    its children. MJX does not use these trees.
    """
    start, count = model.body_bvhadr[0], model.body_bvhnum[0]
    if start < 0:
        return
    geom0 = model.body_geomadr[0]
    for node in range(start + count - 1, start - 1, -1):  # children come after their parent
        left, right = model.bvh_child[node]
        if left < 0 and right < 0:
            g = geom0 + model.bvh_nodeid[node]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            rot = rot.reshape(3, 3)
            centre = model.geom_pos[g] + rot @ model.geom_aabb[g, :3]
            half = np.abs(rot) @ model.geom_aabb[g, 3:]
        else:
            kids = [start + k for k in (left, right) if k >= 0]
            lo = np.min([model.bvh_aabb[k, :3] - model.bvh_aabb[k, 3:] for k in kids], axis=0)
            hi = np.max([model.bvh_aabb[k, :3] + model.bvh_aabb[k, 3:] for k in kids], axis=0)
            centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        model.bvh_aabb[node] = np.concatenate([centre, half])


def steps_spec(
    num_steps: int = c.NUM_STEPS,
    height: float = c.STEP_DEFAULT_HEIGHT,
    width: float = c.STEP_DEFAULT_WIDTH,
    start_x: float = c.STEP_DEFAULT_START_X,
    scene_xml=c.SCENE_XML,
) -> mujoco.MjSpec:
    """The flat MJX scene (or ``scene_xml``, e.g. ``constants.SCENE_FULL_XML``) plus ``num_steps``
    equal box steps ``step_i`` (terrain-like geoms).

    The boxes are static world geoms with the floor's contact settings (contype 1, conaffinity 0,
    priority 1, condim 3, friction 0.8): the feet collide with them, nothing else does. Like
    scene_steps.xml it sets MJX's ``max_contact_points`` to :data:`STEPS_MAX_CONTACTS` (the C
    engine does not read it).
    """
    if num_steps < 1:
        raise ValueError(f"steps_spec: num_steps must be >= 1, got {num_steps}")
    spec = mujoco.MjSpec.from_file(str(scene_xml))
    spec.modelname = "a1 scene_steps"
    if not any(n.name == "max_contact_points" for n in spec.numerics):
        spec.add_numeric(name="max_contact_points", data=[STEPS_MAX_CONTACTS])
    pos, size = step_geometry(np.full(num_steps, height), np.full(num_steps, width), start_x)
    for i in range(num_steps):
        spec.worldbody.add_geom(
            name=f"step_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=np.asarray(pos[i], dtype=np.float64),
            size=np.asarray(size[i], dtype=np.float64),
            contype=1,
            conaffinity=0,
            priority=1,
            condim=3,
            friction=[c.FOOT_FRICTION, 0.02, 0.01],
            material="step",
        )
    return spec


def feet_terrain_distance(
    contact_geom: jax.Array, contact_dist: jax.Array, feet_geom_ids: jax.Array
) -> jax.Array:
    """Signed distance of each foot sphere to the nearest terrain geom it can touch, from contacts.

    MJX fills its contact slots every step whether or not the pair touches, so the nearest
    terrain of each foot is the minimum ``dist`` over its slots. On flat ground there is one slot
    per foot; in the steps scenes MJX keeps the :data:`STEPS_MAX_CONTACTS` slots of smallest
    distance, which hold every touching pair, so a foot far above the terrain may have none
    (``inf``). ``dist <= threshold`` (a few mm) reads as "foot on the ground" on floor and steps
    alike; foot height (site z - radius) is only right on the flat floor.

    Args:
        contact_geom: (ncon, 2) geom ids of each contact slot (``data._impl.contact.geom`` in MJX,
            ``data.contact.geom[:data.ncon]`` in the C engine).
        contact_dist: (ncon,) signed distances of the slots [m], negative when penetrating.
        feet_geom_ids: (4,) geom ids of the feet, FR, FL, RR, RL.

    Returns:
        (4,) distance per foot [m]; ``inf`` for a foot without any contact slot.
    """
    contact_geom = jnp.asarray(contact_geom)
    feet = jnp.asarray(feet_geom_ids)
    involved = (contact_geom[None, :, 0] == feet[:, None]) | (contact_geom[None, :, 1] == feet[:, None])
    return jnp.min(jnp.where(involved, jnp.asarray(contact_dist)[None, :], jnp.inf), axis=-1)
