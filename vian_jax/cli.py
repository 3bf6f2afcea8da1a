"""What the command-line entry points share: quiet third-party start-up lines and the `--help` page.

:func:`quiet_third_party` silences what the libraries under us print on every run and that says
nothing about it (PyOpenGL's missing accelerator, MJX's optional Warp backend, MJX's device
choice, JAX's TPU probe); warnings and errors of every library, and
all of our own lines, still show. :func:`train_help` is `python -m vian_jax.train --help`: every configuration field with its
composed value and the docstring that the dataclass carries under it, the env's fields included.
:func:`cli_errors` turns a command's expected errors into one line and an exit code, and
:func:`one_line_warnings` its warnings into one line each.
"""

from __future__ import annotations

import _thread
import ast
import contextlib
import dataclasses
import importlib.resources
import inspect
import io
import logging
import os
import sys
import textwrap
import typing
from typing import Any

from vian_jax._gl import default_gl, has_display  # noqa: F401  (cli.has_display, cli.default_gl)

#: Exit code of a command that stops with its one `[vian_jax] error: ...` line (argparse's code for a
#: usage error; Python's own uncaught exceptions exit 1).
ERROR_EXIT = 2
#: Set to 1 to see the traceback of an error that the command line otherwise prints as one line.
DEBUG_ENV = "VIAN_DEBUG"
#: Loggers whose INFO lines we drop (their warnings still show): PyOpenGL's "No OpenGL_accelerate
#: module loaded", JAX's "Unable to initialize backend 'tpu'".
QUIET_LOGGERS: tuple[str, ...] = ("OpenGL.acceleratesupport", "jax._src.xla_bridge")
#: Packages that log INFO lines on the root logger itself: MJX ("Using JAX default device: cpu:0.",
#: once per model put on the device).
ROOT_INFO_SOURCES: tuple[str, ...] = ("/mujoco/mjx/",)
#: Lines that `import mujoco.mjx` prints where the optional Warp backend is not installed.
WARP_LINES: tuple[str, ...] = ("Failed to import warp:", "Failed to import mujoco_warp:")


class _RootInfoFilter(logging.Filter):
    """Drops the INFO lines that the packages of :data:`ROOT_INFO_SOURCES` log on the root logger;
    their warnings pass."""

    def filter(self, record: logging.LogRecord) -> bool:
        path = record.pathname.replace("\\", "/")
        return record.levelno >= logging.WARNING or not any(source in path for source in ROOT_INFO_SOURCES)


def positive_int(text: str) -> int:
    """argparse's `type` for a count: a positive integer (argparse prints the ArgumentTypeError as its one-line usage error)."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text}: expected a positive integer (1 or more)")
    return value


def quiet_third_party() -> None:
    """Silences the third-party start-up lines named above; idempotent, call it first in an entry point.

    Picks MuJoCo's headless OpenGL backend first (:func:`default_gl`), then imports ``mujoco.mjx``
    once with its standard output captured and prints back every captured line except
    :data:`WARP_LINES`, so that the later imports find it loaded.
    """
    default_gl()
    for name in QUIET_LOGGERS:
        logger = logging.getLogger(name)
        if logger.level < logging.WARNING:
            logger.setLevel(logging.WARNING)
    root = logging.getLogger()
    if not any(isinstance(f, _RootInfoFilter) for f in root.filters):
        root.addFilter(_RootInfoFilter())
    if "mujoco.mjx" in sys.modules:
        return
    captured = io.StringIO()
    with contextlib.redirect_stdout(captured):
        import mujoco.mjx  # noqa: F401  (loaded here so that its Warp probe prints into `captured`)
    for line in captured.getvalue().splitlines():
        if not line.startswith(WARP_LINES):
            print(line)


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of the dataclass ``cls`` (the string right after the
    field's annotation), whitespace collapsed; fields without one are absent. A field declared
    again in a subclass (a task's default over `A1EnvConfig`'s) takes the subclass's docstring."""
    docs = {}
    for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for node, after in zip(body, body[1:]):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(after, ast.Expr)
                and isinstance(after.value, ast.Constant)
                and isinstance(after.value.value, str)
            ):
                docs[node.target.id] = " ".join(after.value.value.split())
    return docs


def field_rows(cls: type, values: dict[str, Any], prefix: str = "") -> list[tuple[str, Any, str]]:
    """(dotted key, value, docstring) of every field of the dataclass ``cls``, nested dataclasses
    expanded into their own fields (a row with value ``dataclasses.MISSING`` heads each);
    ``values`` is the plain nested dict of one instance."""
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    rows: list[tuple[str, Any, str]] = []
    for f in dataclasses.fields(cls):
        key = prefix + f.name
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            rows.append((key, dataclasses.MISSING, docs.get(f.name, "")))
            rows += field_rows(kind, values[f.name], key + ".")
        else:
            rows.append((key, values[f.name], docs.get(f.name, "")))
    return rows


def _value_text(value: Any) -> str:
    """A value as the command line writes it (``null``, ``true``, ``[1, 2]``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value_text(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_value_text(v)}" for k, v in value.items()) + "}"
    return str(value)


def _format_rows(rows: list[tuple[str, Any, str]], width: int = 100) -> list[str]:
    lines = []
    for key, value, doc in rows:
        if value is dataclasses.MISSING:
            lines.append(f"  {key}.*   {doc}")
            continue
        lines.append(f"  {key}={_value_text(value)}")
        lines += textwrap.wrap(doc, width, initial_indent=" " * 6, subsequent_indent=" " * 6)
    return lines


def config_groups() -> dict[str, list[str]]:
    """The config groups of ``vian_jax/conf/`` and their options (``gait``: ``dog``, ``horse``, ...)."""
    root = importlib.resources.files("vian_jax.conf")
    return {
        group.name: sorted(p.name.removesuffix(".yaml") for p in group.iterdir() if p.name.endswith(".yaml"))
        for group in sorted(root.iterdir(), key=lambda p: p.name)
        if group.is_dir() and any(p.name.endswith(".yaml") for p in group.iterdir())
    }


def first_of_each_sweep(overrides: list[str]) -> list[str]:
    """`overrides` with each of Hydra's sweeps (`seed=0,1,2`, `gait=horse,dog`, `x=range(3)`) replaced
    by its first value: what the `--help` page of a multirun (`-m`) composes. An override Hydra's
    parser refuses is a ValueError naming it."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    parser, out = OverridesParser.create(), []
    for text in overrides:
        try:
            override = parser.parse_override(text)
        except HydraException as err:
            raise ValueError(f"{text}: not a valid override ({str(err).splitlines()[0]})") from None
        if override.is_sweep_override():
            first = next(iter(override.sweep_string_iterator()))
            text = f"{override.get_key_element()}={first}"
        out.append(text)
    return out


def train_help(overrides: list[str] | tuple[str, ...] = ()) -> str:
    """The page of `python -m vian_jax.train [overrides] --help`: groups, then every field of the
    run's configuration and of its task's environment, each with its value as composed from
    ``overrides`` and its docstring."""
    from omegaconf import OmegaConf

    from vian_jax import config as config_lib
    from vian_jax import tasks
    from vian_jax.learn import runs

    cfg = config_lib.compose(list(overrides))
    values = dataclasses.asdict(cfg)
    env_values = OmegaConf.to_container(OmegaConf.structured(runs.resolved_env(cfg)))  # plain YAML values
    ev = runs.resolved_eval(cfg)
    eval_values = OmegaConf.to_container(OmegaConf.structured(ev))
    rows = [row for row in field_rows(config_lib.TrainConfig, values) if row[0] not in ("env", "eval")]
    env_cls = type(tasks.default_config(cfg.task))
    shown = " ".join(overrides) or "none"
    others = [t for t in tasks.NAMES if t != cfg.task]
    lines = [
        "usage: python -m vian_jax.train [KEY=VALUE ...]       (-m KEY=A,B ... for a sweep)",
        "",
        "Trains a policy on a clip, evaluates and exports it, renders a rollout video (README.md). Values",
        f"below are those composed from the overrides given ({shown}).",
        "",
        "Config groups (vian_jax/conf/; the tasks' own, vian_jax/tasks/<task>/defaults.yaml), GROUP=OPTION:",
        *(f"  {group}: {', '.join(options)}" for group, options in {**config_groups(), "task": tasks.NAMES}.items()),
        "",
        f"Run fields ({config_lib.TrainConfig.__module__}.{config_lib.TrainConfig.__name__}):",
        *_format_rows(rows),
        "",
        f"Evaluation fields of task={cfg.task} ({type(ev).__module__}.{type(ev).__name__}), as eval.KEY=VALUE:",
        *_format_rows(field_rows(type(ev), eval_values, "eval.")),
        "",
        f"Environment fields of task={cfg.task} ({env_cls.__module__}.{env_cls.__name__}), as env.KEY=VALUE:",
        *_format_rows(field_rows(env_cls, env_values, "env.")),
        "",
        *(f"task={t} --help lists the {t} environment's and evaluation's fields." for t in others),
        "Hydra's own options: --hydra-help.",
    ]
    return "\n".join(lines)


def smoke_note(cfg: Any) -> str:
    """What a run of preset=smoke has shown, and what it cannot (printed at its end)."""
    from vian_jax import tasks
    from vian_jax.learn import runs

    cfg = dataclasses.replace(cfg, eval=runs.resolved_eval(cfg))  # a composed cfg too: the task's protocol
    e = cfg.eval
    video = ", video" if cfg.video else ""  # video=false skips it
    note = (
        f"[vian_jax] preset=smoke: every stage ran end to end (reference, compile, {cfg.ppo.num_timesteps} PPO steps,"
        f" export, evaluation over {e.num_trials} trials{video}). It cannot train a policy, so success 0.00 is expected"
    )
    note += tasks.get(cfg.task).smoke_note(cfg)  # the task's reason its short trials cannot succeed
    return note + ". Without the preset a run trains tens of millions of steps (a GPU job) and evaluates 20 randomized trials."


@contextlib.contextmanager
def one_line_warnings(translate=None, skip=None):
    """Within it, each of vian_jax's warnings (raised in its modules, or of its own categories: other
    libraries' stay as they are) is one ``[vian_jax] warning: <message>`` line on stderr, printed when
    raised (flushed, so it stands where it happened among the command's lines) and once: the same
    text again is dropped. ``translate(text)`` puts it in the command's own syntax; where
    ``skip(text)`` is true it is not printed (a line the command's summary shows anyway). It yields
    that printer, ``say(message)``, for warnings a command held back (`warnings.catch_warnings`)."""
    import warnings

    seen: set[str] = set()

    def say(message) -> None:
        text = str(message) if translate is None else translate(str(message))
        if text in seen or (skip is not None and skip(text)):
            return
        seen.add(text)
        print(f"[vian_jax] warning: {text}", file=sys.stderr, flush=True)

    package = os.path.dirname(os.path.abspath(__file__))
    others = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        ours = os.path.abspath(str(filename)).startswith(package + os.sep) or category.__module__.startswith("vian_jax")
        if ours:
            say(message)
        else:  # another library's warning stays as that library wrote it
            others(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():  # restores showwarning and the filters on the way out
        warnings.showwarning = show
        yield say


def _interrupts_delivered_again(previous):
    """A `sys.unraisablehook` that hands a KeyboardInterrupt Python could not raise (one raised inside a
    garbage-collector callback, as JAX's `_xla_gc_callback`, or a `__del__`, where Python prints
    "Exception ignored in" and drops it) back to the main thread as a new SIGINT; others go to `previous`."""
    def hook(unraisable) -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            # from another thread: handled where the main thread runs Python next, past this hook
            _thread.start_new_thread(_thread.interrupt_main, ())
        else:
            previous(unraisable)
    return hook


@contextlib.contextmanager
def cli_errors(*kinds: type[BaseException]):
    """A command line's errors of `kinds` (and Ctrl-C) as one line on stderr with their notes, and exit
    code 2 (:data:`ERROR_EXIT`; 130 for Ctrl-C, the shell's convention for SIGINT); with VIAN_DEBUG=1
    the traceback instead. A Ctrl-C that lands in a garbage-collector callback is not lost
    (`_interrupts_delivered_again`)."""
    previous = sys.unraisablehook
    sys.unraisablehook = _interrupts_delivered_again(previous)
    try:
        yield
    except KeyboardInterrupt as err:
        _exit_line("interrupted", err, 130)
    except kinds as err:
        _exit_line("error", err, ERROR_EXIT)
    finally:
        sys.unraisablehook = previous


#: The optional extras (pyproject.toml's [project.optional-dependencies]) and the modules each brings.
EXTRAS: dict[str, tuple[str, ...]] = {
    "deploy": ("onnx", "onnxruntime"), "h5": ("tables", "pandas"), "tb": ("tensorboard",),
    "formats": ("movement",),
}


def install_hint(err: ImportError) -> str:
    """"<module> comes with the <extra> extra: pip install -e '.[<extra>]'" for a module of :data:`EXTRAS`, else ""."""
    name = (getattr(err, "name", None) or "").split(".")[0]
    extra = next((extra for extra, modules in EXTRAS.items() if name in modules), None)
    if extra is None:
        return ""
    return f"{name} comes with the {extra} extra: pip install -e '.[{extra}]' (or pip install 'vian_jax[{extra}]')"


def _exit_line(what: str, err: BaseException, code: int) -> None:
    if os.environ.get(DEBUG_ENV) == "1":
        raise err
    hint = install_hint(err) if isinstance(err, ImportError) else ""
    text = "; ".join(str(x) for x in (err, *getattr(err, "__notes__", ()), hint) if str(x))
    print(f"[vian_jax] {what}{': ' + text if text else ''}", file=sys.stderr, flush=True)
    sys.exit(code)
