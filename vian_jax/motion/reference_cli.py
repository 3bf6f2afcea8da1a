"""`python -m vian_jax.reference INPUT [--out ref.npz] [--figures DIR]`: a keypoint file or built-in clip -> reference.

The motion adaptor's command line (also `vian-reference`): reads the clip, builds the gait or
aperiodic reference (vian_jax.motion.reference), prints what it read and built, and writes the .npz
(with --out; without it, nothing) and, with --figures, the figures of vian_jax.motion.plots. Every
path and option problem is one `[vian_jax] error: ...` line on stderr before any work; a clip that
cannot be turned into a reference is one such line too (exit code 2 for both). Warnings are one
`[vian_jax] warning: ...` line each, once, before the reference's summary (one the summaries already
show is not repeated). Messages name this command's options (`--period 0.4`, `--fps 100`), where the
library's name the keyword arguments and the training's fields (`period=0.4`).
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from vian_jax.motion.reference import (
    CONTACTS,
    DEFAULT_GRID,
    GROUNDS,
    ReferenceBuildError,
    build_aperiodic_reference,
    build_reference,
    describe,
    save_reference,
    time_reference,
)


def _check_writable(path: Path, option: str, *, folder: bool) -> None:
    """Raises OSError (one line naming `option`) unless `path` can be written: a file (`folder`
    False) or a folder (True), its parent folders made as needed. Checked before any work."""
    import tempfile

    if path.exists() and path.is_dir() != folder:
        raise OSError(f"{option} {path}: {'not a directory' if folder else 'is a directory'}")
    base = path if folder and path.is_dir() else path.parent
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise OSError(f"{option} {path}: {base} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as e:
        raise OSError(f"{option} {path}: cannot write there ({e.strerror or e})") from None


def _check_options(args: argparse.Namespace, aperiodic: bool) -> None:
    """OSError (one line naming the option) for a value no reference is built with, or an --out
    that would not be written under the name given."""
    least = 2 if aperiodic else 4
    if args.grid is not None and args.grid < least:
        raise OSError(f"--grid {args.grid}: expected at least {least} samples per {'clip' if aperiodic else 'cycle'}")
    if not 0.0 <= args.likelihood_cutoff <= 1.0:
        raise OSError(f"--likelihood-cutoff {args.likelihood_cutoff:g}: expected a likelihood in [0, 1]")
    if args.max_gap < 0:
        raise OSError(f"--max-gap {args.max_gap}: expected a number of frames >= 0")
    for option, value in (("--period", args.period), ("--image-height", args.image_height)):
        if value is not None and not value > 0:
            raise OSError(f"{option} {value:g}: expected a number > 0")
    if args.out is not None and Path(args.out).suffix != ".npz":
        raise OSError(f"--out {args.out}: expected a .npz file name (the reference is a NumPy archive),"
                      f" e.g. --out {Path(args.out).with_suffix('.npz')}")


def in_this_syntax(text: str, parser: argparse.ArgumentParser | None = None) -> str:
    """A library message in this command's syntax: each keyword that is one of its options
    (`period=0.3967`, `fps=...`, `frames=START:STOP`, `skip_bad_rows=true`) as the option
    (`--period 0.3967`, `--fps ...`, `--frames START:STOP`, `--skip-bad-rows`), `mapping={role: bodypart}`
    and `mapping.ROLE=NAME` as `--mapping`. A guess that already gives both command lines ("python -m
    vian_jax.train: ...; python -m vian_jax.reference: ...") is kept as it is."""
    parser = parser or _parser()
    options = {a.dest: a for a in parser._actions if a.option_strings and a.option_strings[0].startswith("--")}
    head, sep, guess = text.partition("python -m vian_jax.train: ")

    def option(m: re.Match) -> str:
        action = options[m.group(1)]
        if action.nargs == 0:  # a switch: skip_bad_rows=true -> --skip-bad-rows
            return action.option_strings[0]
        return f"{action.option_strings[0]} {m.group(2)}"

    keys = "|".join(sorted((re.escape(k) for k in options if k != "mapping"), key=len, reverse=True))
    head = re.sub(rf"(?<![\w.\-])({keys})=(\S*)", option, head)
    head = head.replace("mapping={role: bodypart}", "--mapping role=bodypart,...")
    head = re.sub(r"mapping\.(\w+)=(\S+)(?: mapping\.(\w+)=(\S+))+",
                  lambda m: "--mapping " + ",".join(re.findall(r"mapping\.(\w+=\S+)", m.group(0))), head)
    head = re.sub(r"mapping\.(\w+) and mapping\.(\w+)", r"\1 and \2 in --mapping", head)
    head = re.sub(r"mapping\.(\w+)", r"\1 in --mapping", head)
    return head + sep + guess


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m vian_jax.reference",
        description="Motion adaptor: a keypoint file (or built-in clip) -> reference .npz and figures.",
    )
    p.add_argument("input", metavar="INPUT", help="DeepLabCut CSV/H5 file, a flat CSV table (nose_x, nose_y, "
                   "nose_likelihood, ... or SLEAP's nose.x, ...), another tool's file with --source-software, or a built-in clip: horse_walk, dog_trot, backflip")
    p.add_argument("--out", default=None, help="output reference file (.npz); without it the clip is only read and "
                   "summarized")
    p.add_argument("--mapping", default=None, help="body parts for the roles: a built-in name (vian, "
                   "superanimal_quadruped, horse10), pairs head=nose,rump=croup,FR=...,FL=...,RR=...,RL=..., or a "
                   ".yaml/.json file of role: bodypart (default: detect); for a near-side-only clip of a walk, trot "
                   "or pace give head, rump and one fore and one hind foot (the far-side feet are built from them)")
    p.add_argument("--individual", default=None, help="animal to read from a multi-animal file")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the file's JSON sidecar)")
    p.add_argument("--likelihood-cutoff", type=float, default=0.6, help="points below it are missing (default 0.6)")
    p.add_argument("--max-gap", type=int, default=6, help="longest run of missing frames interpolated (default 6)")
    p.add_argument("--image-height", type=float, default=None, help="image height to flip y about [px] "
                   "(default: the sidecar's, else the largest confident y)")
    p.add_argument("--skip-bad-rows", action="store_true", help="leave out CSV rows whose cell count differs "
                   "from the header (their frames become gaps) instead of stopping")
    p.add_argument("--source-software", default=None, help="read through the movement package: SLEAP, "
                   "LightningPose, Anipose, NWB, DeepLabCut (default: .slp/.nwb there, DeepLabCut files here)")
    p.add_argument("--frames", default=None, metavar="START:STOP", help="video frames to use, STOP not included "
                   "(e.g. 190:540), 'all', or 'auto' (default: the longest stretch with the animal in view, its body "
                   "axis steady, moving one way; the report names what was left out and why)")
    p.add_argument("--no-x11", action="store_true", help="the paper's RL ablation: raw trajectories, only scaled")
    p.add_argument("--aperiodic", action="store_true", help="build an aperiodic (key-frame) reference; implied for 'backflip'")
    p.add_argument("--figures", default=None, metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--grid", type=int, default=None, help=f"samples per cycle (gaits, default {DEFAULT_GRID}) or per clip")
    p.add_argument("--period", type=float, default=None, help="gait period in seconds (default: measured)")
    p.add_argument("--contact", choices=CONTACTS, default="speed", help="gait contact rule: speed (a foot slower "
                   "than 0.3 of the body over the ground, frame by frame; default) or height (the paper's gamma rule)")
    p.add_argument("--ground", choices=GROUNDS, default="stance", help="gait foot heights against the ground "
                   "line of the stance feet (default; a panning camera cancels) or the image row")
    p.add_argument("--index", choices=("cycle", "time"), default="cycle", help="gait reference as one folded "
                   "cycle (default) or the clip's own cycles one after another in time")
    return p


def _held_back(say, call):
    """``call()`` with its warnings held back: (its result, their messages); on an error they are said
    (``say``) first."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            return call(), [w.message for w in caught]
        except BaseException:
            for w in caught:
                say(w.message)
            raise


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m vian_jax.reference`` / ``vian-reference``: see ``--help``. Returns the exit status."""
    from vian_jax import cli
    from vian_jax.motion.keypoints import KeypointsError, load_keypoints, parse_frames, parse_mapping
    from vian_jax.motion.keypoints.dlc import check_file
    from vian_jax.motion.period import PeriodError

    parser = _parser()
    args = parser.parse_args(argv)
    syntax = lambda text: in_this_syntax(text, parser)  # noqa: E731
    try:
        from vian_jax import examples

        names = tuple(examples.NAMES)
    except ImportError:
        examples, names = None, ()
    aperiodic = args.aperiodic
    if args.input in names:
        path = examples.example_path(args.input)
        aperiodic = aperiodic or args.input == "backflip"
    else:
        path = Path(args.input).expanduser()
        if not path.exists():
            print(f"[vian_jax] error: {args.input}: no such file, and not a built-in clip ({', '.join(names)})", file=sys.stderr)
            return 2
    try:  # every path and option problem before any work
        _check_options(args, aperiodic)
        check_file(path)
        mapping = parse_mapping(args.mapping, "--mapping")
        parse_frames(args.frames, "--frames ")
        if args.out is not None:
            _check_writable(Path(args.out), "--out", folder=False)
        if args.figures:
            _check_writable(Path(args.figures), "--figures", folder=True)
    except (KeypointsError, OSError) as e:
        print(f"[vian_jax] error: {syntax(str(e))}", file=sys.stderr)
        return 2
    shown: list[str] = []  # the summaries printed: a warning one of them shows is not repeated

    def in_summaries(text: str) -> bool:
        said = text.partition(": ")[2] or text  # "<file>: <what>"
        return any(said in block for block in shown)

    with cli.one_line_warnings(translate=syntax, skip=in_summaries) as say:
        try:
            kp, held = _held_back(say, lambda: load_keypoints(
                path, mapping, individual=args.individual, fps=args.fps, likelihood_cutoff=args.likelihood_cutoff,
                max_gap=args.max_gap, image_height=args.image_height, skip_bad_rows=args.skip_bad_rows,
                source_software=args.source_software, frames=args.frames, period=args.period,
            ))
            shown.append(kp.summary())
            print(shown[-1], flush=True)
            for message in held:
                say(message)

            def build():
                if aperiodic:
                    return build_aperiodic_reference(kp, grid=args.grid, return_details=True)
                built = build_reference(
                    kp, use_x11=not args.no_x11, period=args.period, grid=DEFAULT_GRID if args.grid is None else args.grid,
                    contact=args.contact, ground=args.ground, return_details=True,
                )
                kp.check_gait_period(float(built[0].period))
                return built

            (ref, details), held = _held_back(say, build)
            one_cycle = ref
            if not aperiodic and args.index == "time":
                ref = time_reference(ref, details)
            shown.append(describe(ref))
            for message in held:
                say(message)
        except (KeypointsError, PeriodError, ReferenceBuildError) as e:
            print(f"[vian_jax] error: {syntax(str(e))}", file=sys.stderr)
            return 2
    print(shown[-1])
    if args.out is not None:
        print(f"  wrote {save_reference(ref, args.out)}")
    if args.figures:
        from vian_jax.motion import plots

        for fig in plots.reference_figures(one_cycle, details, args.figures):  # the folded cycle either way
            print(f"  wrote {fig}")
    if args.out is None:
        print("  no --out given: the reference is not written (add --out ref.npz to write it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
