"""Body-part names -> the six roles VIAN uses (head, rump and the four feet in the robot's order).

A mapping gives, per role, the body-part names to look for, best first: the first one present in the
file is used. Built-in mappings:

- ``"vian"``: the names of vian_jax's own example clips and of `vian_jax.examples.mocap`.
- ``"superanimal_quadruped"``: DeepLabCut's SuperAnimal-Quadruped model (39 keypoints). Head is the
  nose (else upper_jaw, else neck_base), rump the tail base (else back_end).
- ``"horse10"``: the Horse-10 data set (22 keypoints). "Near" is the horse's left side, "off" its
  right side (horsemen's usage). Head is the Nose (else Eye), rump the Ischium, the point of the
  buttock (else Hip, the point of the hip).

A dict may leave out the far-side feet of a side view (near side only: head, rump, one fore and one
hind foot); `vian_jax.motion.keypoints.nearside` builds them. One body part for two roles is an
error.

When none fits, `guess_mapping` proposes one from the file's own names and the error prints it in
both command lines' syntax (`mapping_overrides`). `parse_mapping` reads what a command line gives:
a built-in name, ``role=bodypart`` pairs, or a YAML/JSON file of role: bodypart.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from vian_jax.motion.keypoints.errors import KeypointsError

#: The six roles, in this order everywhere: head, rump, then the feet FR, FL, RR, RL.
ROLES: tuple[str, ...] = ("head", "rump", "FR", "FL", "RR", "RL")
#: The four feet, in the robot's (vendor's) order.
FEET: tuple[str, ...] = ROLES[2:]

BUILTIN_MAPPINGS: dict[str, dict[str, tuple[str, ...]]] = {
    "vian": {
        "head": ("head",),
        "rump": ("rump",),
        "FR": ("front_right_foot",),
        "FL": ("front_left_foot",),
        "RR": ("rear_right_foot",),
        "RL": ("rear_left_foot",),
    },
    "superanimal_quadruped": {
        "head": ("nose", "upper_jaw", "neck_base"),
        "rump": ("tail_base", "back_end"),
        "FR": ("front_right_paw",),
        "FL": ("front_left_paw",),
        "RR": ("back_right_paw",),
        "RL": ("back_left_paw",),
    },
    "horse10": {
        "head": ("Nose", "Eye"),
        "rump": ("Ischium", "Hip"),
        "FR": ("Offfrontfoot",),
        "FL": ("Nearfrontfoot",),
        "RR": ("Offhindfoot",),
        "RL": ("Nearhindfoot",),
    },
}


def _candidates(value: str | Sequence[str], source: str, role: str) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    vals = tuple(value)
    if not vals or not all(isinstance(v, str) for v in vals):
        raise KeypointsError(
            f"{source}: mapping for role {role!r} must be a body-part name or a list of names, got {value!r}"
        )
    return vals


def _find(cands: tuple[str, ...], bodyparts: Sequence[str]) -> str | None:
    for c in cands:
        if c in bodyparts:
            return c
    lower = {b.lower(): b for b in bodyparts}
    for c in cands:
        if c.lower() in lower:
            return lower[c.lower()]
    return None


def _missing_roles(spec: Mapping[str, tuple[str, ...]], bodyparts: Sequence[str]) -> list[str]:
    return [r for r in ROLES if _find(spec[r], bodyparts) is None]


def resolve_mapping(
    mapping: str | Mapping[str, str | Sequence[str]] | None,
    bodyparts: Sequence[str],
    source: str = "<keypoints>",
    facing: Callable[[str, str], int | None] | None = None,
) -> tuple[str, dict[str, str]]:
    """Pick the body part for every role.

    Args:
        mapping: a built-in mapping's name, a dict role -> body-part name (or list of names, best
            first), or None to use the first built-in mapping (in the order vian,
            superanimal_quadruped, horse10) that finds all six roles.
        bodyparts: the file's body parts.
        source: the file, for error messages.
        facing: ``facing(head, rump)``: +1 / -1 where the animal faces right / left in the file (None
            unknown), asked only when no mapping fits and the guess is a near-side one (`guess_mapping`).

    Returns (mapping name or "custom", {role: bodypart}). Matching is exact first, then
    case-insensitive.

    Raises:
        KeypointsError: unknown mapping name, a role missing from a dict, or a body part not in the
            file (the message lists the file's body parts).
    """
    bodyparts = list(bodyparts)
    if mapping is None:
        misses = {}
        for name, spec in BUILTIN_MAPPINGS.items():
            miss = _missing_roles(spec, bodyparts)
            if not miss:
                return name, {r: _find(spec[r], bodyparts) for r in ROLES}  # type: ignore[misc]
            misses[name] = miss
        detail = "; ".join(f"{n} lacks {m}" for n, m in misses.items())
        guess = guess_mapping(bodyparts)
        side = None
        if facing is not None and "head" in guess and "rump" in guess and not any(
                _leg(guess[f]) in _ROLE_OF_LEG for f in FEET if f in guess):
            side = facing(guess["head"], guess["rump"])
            guess = guess_mapping(bodyparts, side)
        raise KeypointsError(
            f"{source}: no built-in body-part mapping fits this file ({detail}). The file has body "
            f"parts {bodyparts}; pass mapping={{role: bodypart}} for the roles {list(ROLES)}, or for a side "
            f"view head, rump and one fore and one hind foot (FR = front right foot, RL = rear left; left = the "
            f"animal's left, 'near' for horses). "
            + _near_side_note(guess, side) + mapping_overrides(guess)
        )
    if isinstance(mapping, str):
        if mapping not in BUILTIN_MAPPINGS:
            raise KeypointsError(
                f"{source}: unknown mapping {mapping!r}; built-in mappings are {list(BUILTIN_MAPPINGS)} "
                "(or pass a dict role -> bodypart)"
            )
        name, spec = mapping, BUILTIN_MAPPINGS[mapping]
    elif isinstance(mapping, Mapping):
        check_roles(mapping, f"{source}: mapping")
        name, spec = "custom", {r: _candidates(mapping[r], source, r) for r in ROLES if r in mapping}
    else:
        raise KeypointsError(f"{source}: mapping must be None, a name or a dict, got {type(mapping).__name__}")
    out: dict[str, str] = {}
    for r in spec:
        bp = _find(spec[r], bodyparts)
        if bp is None:
            raise KeypointsError(
                f"{source}: missing body part for role {r!r} (looked for {list(spec[r])}, mapping "
                f"{name!r}); the file has body parts {bodyparts}"
            )
        out[r] = bp
    _check_distinct(out, source)
    return name, out


#: The other foot of each foot's left/right pair (a far-side foot is built from it).
PARTNER: dict[str, str] = {"FR": "FL", "FL": "FR", "RR": "RL", "RL": "RR"}


def far_side_roles(mapped: Sequence[str]) -> tuple[str, ...]:
    """The feet a mapping leaves out (built from their partner half a cycle apart), in ROLES order."""
    return tuple(f for f in FEET if f not in mapped)


def check_roles(roles: Sequence[str] | Mapping[str, object], where: str) -> None:
    """Raise unless `roles` are known and hold head, rump and, per left/right pair, at least one
    foot: all four feet, or the near side only (one fore and one hind foot), whose far-side
    feet `vian_jax.motion.keypoints.nearside` builds."""
    roles = list(roles)
    unknown = [k for k in roles if k not in ROLES]
    if unknown:
        raise KeypointsError(f"{where}: unknown roles {unknown}; roles are {list(ROLES)}")
    absent = [r for r in ("head", "rump") if r not in roles]
    if absent:
        raise KeypointsError(f"{where} lacks roles {absent}; it needs head, rump and the feet {list(FEET)}")
    for pair, what in ((("FR", "FL"), "fore"), (("RR", "RL"), "hind")):
        if not any(f in roles for f in pair):
            raise KeypointsError(
                f"{where} maps no {what} foot ({pair[0]} or {pair[1]}); it needs all four feet, or for a "
                "near-side-only clip one fore and one hind foot (e.g. FL and RL)"
            )


def _check_distinct(out: Mapping[str, str], source: str) -> None:
    """One body part given to two roles is an error naming both."""
    seen: dict[str, str] = {}
    for role, bp in out.items():
        if bp in seen:
            raise KeypointsError(
                f"{source}: body part {bp!r} is mapped to both {seen[bp]} and {role}; each role needs its own "
                "body part (for a near-side-only clip leave the far-side feet out of the mapping)"
            )
        seen[bp] = role


#: Words that mark a foot (or its tip) in body-part names.
_FOOT_WORDS = ("hoof", "paw", "foot", "feet", "toe")
#: Two-letter leg codes: (side, end) with side L/R and end F (fore) or H (hind); RR/RL as the robot's.
_LEG_CODES = {"lf": "LF", "fl": "LF", "rf": "RF", "fr": "RF", "lh": "LH", "hl": "LH", "rh": "RH", "hr": "RH",
              "rl": "LH", "rr": "RH"}
#: Head and rump names, best first.
_HEAD_WORDS = ("nose", "snout", "head", "poll")
_RUMP_WORDS = ("tail_base", "tailbase", "root_of_tail", "tail_root", "rump", "croup", "ischium", "tail")
_ROLE_OF_LEG = {"RF": "FR", "LF": "FL", "RH": "RR", "LH": "RL"}


def _tokens(name: str) -> list[str]:
    """Lower-case words of a body-part name (split on _, -, ., spaces and camelCase)."""
    spaced = re.sub(r"(?<=[a-z])(?=[A-Z])", "_", name)
    return [t for t in re.split(r"[_\-.\s]+", spaced.lower()) if t]


def _leg(name: str) -> str | None:
    """"LF", "RF", "LH" or "RH" for a foot's name; "F" or "H" for a fore or hind foot whose name
    gives no side ("Front paw tao", "hindpaw"); else None."""
    toks = _tokens(name)
    if not any(w in t for t in toks for w in _FOOT_WORDS):
        return None
    codes = {_LEG_CODES[t] for t in toks if t in _LEG_CODES}
    if len(codes) == 1:
        return codes.pop()
    low = "_".join(toks)
    left = any(t in ("left", "l") or t.startswith("near") for t in toks) or "left" in low
    right = any(t in ("right", "r") or t.startswith("off") for t in toks) or "right" in low
    fore = any(w in low for w in ("front", "fore"))
    hind = any(w in low for w in ("hind", "rear", "back"))
    if fore == hind or (left and right):
        return None
    end = "F" if fore else "H"
    return end if left == right else ("L" if left else "R") + end


def _best(bodyparts: Sequence[str], words: Sequence[str], avoid: Sequence[str] = ()) -> str | None:
    """The body part matching the earliest of `words` (whole name, else one of its words)."""
    for w in words:
        for bp in bodyparts:
            low = "_".join(_tokens(bp))
            if low == w or (w in _tokens(bp) and not any(a in low for a in avoid)):
                return bp
    return None


def guess_mapping(bodyparts: Sequence[str], facing: int | None = None) -> dict[str, str]:
    """A mapping guessed from body-part names, for the user to check: role -> body part.

    Feet are names with hoof / paw / foot / toe and a leg: LF RF LH RH (or FL FR HL HR), left /
    right / near (the animal's left) / off, front / fore vs hind / rear / back. Head: nose, snout,
    head or poll; rump: tail base, rump, croup, ischium or tail. Roles with no candidate are left out.

    A file whose feet name no side ("Front paw tao", "Hind paw tao": a side view labels the limbs
    nearer the camera) gets a near-side mapping: its fore and hind foot as the side the camera sees
    (`near_side`): the right side (FR, RR) for an animal facing right in the image (``facing`` +1),
    the left (FL, RL) for one facing left (-1) or when ``facing`` is unknown (None).
    """
    out: dict[str, str] = {}
    head = _best(bodyparts, _HEAD_WORDS)
    rump = _best(bodyparts, _RUMP_WORDS, avoid=("end", "tip", "mid"))
    if head:
        out["head"] = head
    if rump:
        out["rump"] = rump
    legs: dict[str, str] = {}
    for bp in bodyparts:
        leg = _leg(bp)
        if leg and leg not in legs:
            legs[leg] = bp
    for leg, role in _ROLE_OF_LEG.items():
        if leg in legs:
            out[role] = legs[leg]
    if not any(r in out for r in FEET) and "F" in legs and "H" in legs:
        side = near_side(facing)
        out[f"F{side}"], out[f"R{side}"] = legs["F"], legs["H"]
    return {r: out[r] for r in ROLES if r in out}


def near_side(facing: int | None) -> str:
    """"R" or "L": the side of the animal a side-view camera sees, from the way it faces in the image
    (+1 right, -1 left, None unknown: "L"). Facing right, its left side is away from the camera."""
    return "R" if facing is not None and facing > 0 else "L"


def _near_side_note(guess: Mapping[str, str], facing: int | None) -> str:
    """What a near-side guess (head, rump, one fore and one hind foot) assumes, for the error message."""
    feet = [r for r in FEET if r in guess]
    if len(feet) != 2 or not {"head", "rump"} <= set(guess):
        return ""
    side = {"R": "right", "L": "left"}[near_side(facing)]
    seen = (f"the animal faces {'right' if facing and facing > 0 else 'left'} in the image (its head "
            f"{'right' if facing and facing > 0 else 'left'} of its rump), so the camera sees its {side} side"
            if facing else f"assuming the camera sees its {side} side (if it faces right in the image, "
            "map them as FR and RR)")
    return (f"Only one side's feet are in the file ({', '.join(guess[r] for r in feet)}): the near side; {seen}. "
            f"The far-side feet may be left out of the mapping: they are built from the near ones half a cycle "
            f"later (a walk, trot or pace). ")


def _quote(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_.?\-]+", name) else "'" + name.replace("'", "\\'") + "'"


def mapping_overrides(guess: Mapping[str, str]) -> str:
    """The guess as ready-to-paste arguments of both command lines ('?' for a role not guessed; a
    near-side guess, head, rump and the fore and hind foot of one side, leaves the far-side feet out)."""
    feet = {f for f in ("FR", "FL", "RR", "RL") if f in guess}
    near = {"head", "rump"} <= set(guess) and feet in ({"FR", "RR"}, {"FL", "RL"})  # one side's feet only
    roles = [r for r in ROLES if r in guess] if near else list(ROLES)
    full = {r: guess.get(r, "?") for r in roles}
    hydra = " ".join(f"mapping.{r}={_quote(p)}" for r, p in full.items())
    pairs = ",".join(f"{r}={p}" for r, p in full.items())
    unsure = [r for r in roles if r not in guess]
    return (
        f"A guess from the file's names, to check{' (replace each ?)' if unsure else ''}: python -m vian_jax.train: {hydra}; "
        f"python -m vian_jax.reference: --mapping {_quote(pairs) if ' ' in pairs else pairs}"
        + (f" (no guess for {unsure})" if unsure else "")
    )


def parse_mapping(value: object, where: str) -> str | dict[str, str | list[str]] | None:
    """A command line's mapping as `resolve_mapping` takes it, checked before any work.

    `value`: None; a dict role -> body part (or list of names); a built-in mapping's name;
    ``"head=nose,FR=RF_hoof_tip,..."``; or the path of a YAML / JSON file holding role: bodypart.
    `where` names the option in messages (``mapping=``, ``--mapping``).

    Raises:
        KeypointsError: an unknown name, a file that is missing or holds no role: bodypart dict,
            unknown or missing roles.
    """
    if value is None:
        return None
    if isinstance(value, str):
        text = value.strip()
        if text.lower().endswith((".yaml", ".yml", ".json")) or Path(text).expanduser().is_file():
            value = _read_mapping_file(Path(text).expanduser(), where)
        elif "=" in text:
            pairs = [p.partition("=") for p in text.split(",") if p.strip()]
            value = {k.strip(): v.strip() for k, _, v in pairs}
            bad = [k for k, eq, v in pairs if not eq or not v.strip()]
            if bad:
                raise KeypointsError(f"{where} {text!r}: expected role=bodypart pairs separated by commas")
        elif text in BUILTIN_MAPPINGS:
            return text
        else:
            raise KeypointsError(
                f"{where} {text!r}: unknown mapping; expected a built-in name {list(BUILTIN_MAPPINGS)}, "
                "role=bodypart pairs (head=nose,rump=tail_base,FR=...,FL=...,RR=...,RL=...) or a .yaml/.json file"
            )
    if not isinstance(value, Mapping):
        raise KeypointsError(f"{where}: expected a name, role=bodypart pairs or a file, got {value!r}")
    out = {str(k): (v if isinstance(v, str) else [str(x) for x in v]) for k, v in value.items()}
    check_roles(out, where.rstrip("="))
    return {r: out[r] for r in ROLES if r in out}


def _read_mapping_file(path: Path, where: str) -> dict:
    if not path.is_file():
        raise KeypointsError(f"{where} {path}: no such mapping file" + (" (a directory)" if path.is_dir() else ""))
    text = path.read_text()
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as e:  # noqa: BLE001 - json and yaml raise their own error types
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise KeypointsError(f"{where} {path}: cannot parse the mapping file: {first}") from None
    if not isinstance(data, dict):
        raise KeypointsError(f"{where} {path}: expected role: bodypart lines (head: nose, FR: ..., ...)")
    return data
