"""The package's shape: its module import graph has no cycle and follows the stages (motion -> sim ->
learn), the stage folders name their modules, no pipeline module branches on a task's name, and no
module but the scene registry branches on a scene's name.

The import graph is read from the source with `ast` (nothing imported).

Every `import` and `from ... import` counts, at any depth: a function-local import is still an
arrow from the module that holds it to the one it names (such imports only hide a cycle until the
function runs). `from P import name` points at the submodule `P.name` where that is a module, else
at `P` itself. Importing `P.sub` also runs `P/__init__.py`, but that implicit arrow is not counted:
a package's `__init__` gathering its submodules is the ordinary shape, not a cycle to untangle.
Imports under `if TYPE_CHECKING:` (never run) and under `if __name__ == "__main__":` (run only when
the file is the program, `python -m pkg.mod`, as a module object of its own) are skipped.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = "vian_jax"
ROOT = Path(__file__).resolve().parent.parent / PACKAGE


def module_files(root: Path = ROOT, package: str = PACKAGE) -> dict[str, Path]:
    """Dotted module name -> source file, for every .py file of the package."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join((package, *parts))] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _is_main_guard(test: ast.expr) -> bool:
    return (isinstance(test, ast.Compare) and isinstance(test.left, ast.Name) and test.left.id == "__name__"
            and len(test.comparators) == 1 and isinstance(test.comparators[0], ast.Constant)
            and test.comparators[0].value == "__main__")


def _imports(tree: ast.AST):
    """Every Import/ImportFrom node of `tree` at any depth, except under `if TYPE_CHECKING:` and
    `if __name__ == "__main__":`."""
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and (_is_type_checking(node.test) or _is_main_guard(node.test)):
            stack.extend(node.orelse)
            continue
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        stack.extend(ast.iter_child_nodes(node))


def import_graph(root: Path = ROOT, package: str = PACKAGE) -> dict[str, set[str]]:
    """module -> the package's modules it imports (see module docstring for the rules)."""
    files = module_files(root, package)
    graph: dict[str, set[str]] = {m: set() for m in files}

    def target(name: str) -> str | None:
        # the longest module of the package that `name` is or lies in
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    for mod, path in files.items():
        is_pkg = path.name == "__init__.py"
        for node in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    base = ".".join([*anchor, *([base] if base else [])])
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base for a in node.names]
            for name in names:
                if name == package or name.startswith(package + "."):
                    t = target(name)
                    if t is not None and t != mod:
                        graph[mod].add(t)
    return graph


def knots(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted: the sets of
    modules that reach each other through imports."""
    index, low, on, stack, comps = {}, {}, set(), [], []

    def visit(v):  # recursive; the package has well under 1000 modules
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(comps)


def shortest_cycle(graph: dict[str, set[str]], knot: list[str]) -> list[str]:
    """A shortest cycle [a, b, ..., a] through the knot's first module, along the graph's arrows."""
    start, members = knot[0], set(knot)
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & members):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return [*reversed(path), start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"{knot} is not a knot")


def describe(graph: dict[str, set[str]], knot: list[str], package: str = PACKAGE) -> str:
    """One knot as text: a shortest cycle, then every arrow between its modules (the ones to cut)."""
    short = lambda m: m.removeprefix(package + ".")  # noqa: E731
    members = set(knot)
    arrows = "; ".join(f"{short(m)} -> {', '.join(map(short, sorted(graph[m] & members)))}" for m in knot)
    return f"{' -> '.join(map(short, shortest_cycle(graph, knot)))}   [arrows inside: {arrows}]"


def test_the_package_has_no_import_cycle():
    graph = import_graph()
    found = knots(graph)
    assert not found, "import cycles among vian_jax's modules (function-local imports count):\n" + "\n".join(
        describe(graph, k) for k in found)


def test_the_checker_finds_local_relative_and_from_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from pkg import b\n")        # function-local
    (pkg / "b.py").write_text("from .sub.c import thing\n")                # relative, a name in c
    (pkg / "sub" / "__init__.py").write_text("from . import c\n")          # package gathering (fine)
    (pkg / "sub" / "c.py").write_text("import pkg.a\nthing = 1\n"
                                      "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pkg.d\n")
    (pkg / "d.py").write_text("import pkg.sub.c\n"                           # only reached under TYPE_CHECKING
                              "if __name__ == '__main__':\n    from pkg import d\n")
    (pkg / "b.py").write_text("from .sub.c import thing\nif __name__ == '__main__':\n    import pkg.a\n")
    graph = import_graph(pkg, "pkg")
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.b"] == {"pkg.sub.c"} and graph["pkg.d"] == {"pkg.sub.c"}
    assert graph["pkg.sub"] == {"pkg.sub.c"} and graph["pkg.sub.c"] == {"pkg.a"}
    assert knots(graph) == [["pkg.a", "pkg.b", "pkg.sub.c"]]
    assert describe(graph, knots(graph)[0], "pkg") == "a -> b -> sub.c -> a   [arrows inside: a -> b; b -> sub.c; sub.c -> a]"
    graph["pkg.d"].discard("pkg.sub.c")
    graph["pkg.sub.c"].discard("pkg.a")
    assert knots(graph) == []


# --------------------------------------------------------------------------------------------
# Stages: the folders follow the pipeline, and each reads only the stages before it.

#: The stage folders in pipeline order: a module of one may import the earlier ones, never a later one.
STAGES = ("motion", "sim", "learn")
#: Top-level modules any stage may use (the configuration object, the CLI helpers, the built-in clips).
SHARED = ("_compat", "_gl", "_lazy", "cli", "config", "conf", "examples")
#: The task folders, vian_jax/tasks/<task>/: each module's stage is its role's, by its file name (the
#: env and the deployed controller read the simulation; the record, the task's commands, the
#: registry `vian_jax.tasks` and `vian_jax.tasks.base` read the learning).
TASKS = "tasks"
TASK_ROLE_STAGES = {"env": "sim", "controller": "sim"}


def own_stage(module: str) -> int | None:
    """The index in STAGES of the stage a module sits in: its stage folder's, or in a task folder
    its role's (TASK_ROLE_STAGES, else learn); None for the package, SHARED and the commands."""
    parts = module.split(".")
    if len(parts) < 2:
        return None
    if parts[1] in STAGES:
        return STAGES.index(parts[1])
    if parts[1] == TASKS:
        role = parts[3] if len(parts) >= 4 else None
        return STAGES.index(TASK_ROLE_STAGES.get(role, "learn"))
    return None


def stage_of(module: str, graph: dict[str, set[str]], package: str = PACKAGE) -> int | None:
    """The index in STAGES of a module's stage: its own (:func:`own_stage`); for another top-level
    module the latest stage it imports; None for the package and SHARED."""
    parts = module.split(".")
    if len(parts) == 1 or parts[1] in SHARED:
        return None
    own = own_stage(module)
    if own is not None:
        return own
    found = [stage_of(t, graph, package) for t in graph[module]]  # the graph has no cycle (test above)
    return max((i for i in found if i is not None), default=None)


def layer_breaks(graph: dict[str, set[str]], package: str = PACKAGE) -> list[str]:
    """Every import from a stage to a later one, as "module -> module"."""
    out = []
    for mod in sorted(graph):
        own = own_stage(mod)
        if own is None:
            continue
        for t in sorted(graph[mod]):
            theirs = stage_of(t, graph, package)
            if theirs is not None and theirs > own:
                out.append(f"{mod.removeprefix(package + '.')} ({STAGES[own]}) -> {t.removeprefix(package + '.')} ({STAGES[theirs]})")
    return out


def test_motion_never_imports_sim_or_learn_and_sim_never_learn():
    broken = layer_breaks(import_graph())
    assert not broken, "imports against the pipeline's order (motion -> sim -> learn; function-local ones count):\n" + "\n".join(broken)


def test_the_layer_check_sees_a_late_import_also_through_a_short_name():
    graph = {"vian_jax": set(), "vian_jax.config": {"vian_jax.sim.robot"}, "vian_jax.train": {"vian_jax.learn.train"},
             "vian_jax.motion.reference": {"vian_jax.config", "vian_jax.train"}, "vian_jax.sim.robot": set(),
             "vian_jax.sim.envs": {"vian_jax.motion.reference", "vian_jax.tasks"},
             "vian_jax.learn.train": {"vian_jax.sim.envs"}, "vian_jax.tasks": set(),
             "vian_jax.tasks.pronk.env": {"vian_jax.sim.envs", "vian_jax.learn.ppo"},
             "vian_jax.tasks.pronk.record": {"vian_jax.tasks.pronk.env", "vian_jax.learn.ppo"},
             "vian_jax.tasks.pronk.controller": {"vian_jax.tasks"}, "vian_jax.learn.ppo": set()}
    assert layer_breaks(graph) == ["motion.reference (motion) -> train (learn)", "sim.envs (sim) -> tasks (learn)",
                                   "tasks.pronk.controller (sim) -> tasks (learn)",
                                   "tasks.pronk.env (sim) -> learn.ppo (learn)"]
    graph["vian_jax.motion.reference"] = {"vian_jax.config"}
    graph["vian_jax.sim.envs"] = {"vian_jax.motion.reference"}
    graph["vian_jax.tasks.pronk.env"] = {"vian_jax.sim.envs"}
    graph["vian_jax.tasks.pronk.controller"] = set()
    assert layer_breaks(graph) == []


def test_each_stage_folder_names_what_it_offers():
    """Every module of a stage folder is in its `__init__`'s MODULES, and every name there resolves."""
    import importlib

    files = module_files()
    for stage in STAGES:
        pkg = importlib.import_module(f"{PACKAGE}.{stage}")
        own = {m.split(".")[2] for m in files if m.startswith(f"{PACKAGE}.{stage}.")}
        assert set(pkg.MODULES) == own, f"vian_jax/{stage}/__init__.py MODULES {sorted(pkg.MODULES)}, files {sorted(own)}"
        assert pkg.__doc__ and all(f"`{m}`" in pkg.__doc__ for m in own), f"vian_jax/{stage}/__init__.py's docstring"
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, f"vian_jax.{stage}.{name}"


#: The commands' modules at the top (`python -m vian_jax.train`) and the stage module whose `main` each calls.
COMMANDS = {"train": "learn.train", "evaluate": "learn.evaluate", "video": "learn.video", "export": "learn.export",
            "play": "learn.play", "backflip_eval": "tasks.backflip.command", "reference": "motion.reference_cli",
            "sweep": "learn.sweep"}


def test_a_command_module_only_calls_its_stage_main():
    """A top-level command module is a docstring and one `if __name__ == "__main__":` block that imports
    its stage module's `main` (and the CLI helpers) and calls it; imported, it defines nothing. No other
    top-level module is left besides SHARED."""
    files = module_files()
    for short, target in COMMANDS.items():
        path = files[f"{PACKAGE}.{short}"]
        body = ast.parse(path.read_text(), str(path)).body
        assert isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant), f"{path.name}: a docstring first"
        assert len(body) == 2 and isinstance(body[1], ast.If) and _is_main_guard(body[1].test), (
            f"{path.name}: expected only a docstring and the `if __name__ == \"__main__\":` block")
        imported = {n.module for n in ast.walk(body[1]) if isinstance(n, ast.ImportFrom)}
        assert f"{PACKAGE}.{target}" in imported and imported <= {f"{PACKAGE}.{target}", PACKAGE}, (path.name, imported)
    top = {m.split(".")[1] for m in files if m.count(".") >= 1}
    assert top == {*STAGES, TASKS, *SHARED, *COMMANDS}, sorted(top ^ {*STAGES, TASKS, *SHARED, *COMMANDS})


def _module_swaps(path: Path) -> list[str]:
    """Lines of a module that put something into, or take something out of, `sys.modules`."""
    def is_sys_modules(node: ast.expr) -> bool:
        return isinstance(node, ast.Attribute) and node.attr == "modules" and isinstance(node.value, ast.Name) \
            and node.value.id == "sys"

    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets = []
        if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Delete)):
            targets = node.targets if isinstance(node, (ast.Assign, ast.Delete)) else [node.target]
        swapped = any(isinstance(t, ast.Subscript) and is_sys_modules(t.value) for t in targets)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and is_sys_modules(node.func.value):
            swapped = swapped or node.func.attr in ("update", "setdefault", "pop", "popitem", "clear")
        if swapped:
            found.append((node.lineno, f"{path.name}:{node.lineno}: {ast.unparse(node)}"))
    return [line for _, line in sorted(found)]


def test_no_module_swaps_itself_into_sys_modules():
    """A name is one module: none of the package's modules replaces an entry of `sys.modules` (an old
    name that is another module once imported)."""
    found = [hit for path in module_files().values() for hit in _module_swaps(path)]
    assert not found, "modules that change sys.modules:\n" + "\n".join(found)


def test_the_swap_finder_sees_the_old_shapes(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("import sys\nsys.modules[__name__] = other\nsys.modules.update(a=b)\ndel sys.modules['x']\n"
                    "fine = 'jax' in sys.modules\nalso_fine = sys.modules.get('jax')\n")
    assert [h.split(": ", 1)[0] for h in _module_swaps(path)] == ["m.py:2", "m.py:3", "m.py:4"]


# --------------------------------------------------------------------------------------------
# Tasks: registered once (vian_jax.tasks.REGISTRY), read from there by the pipeline.

#: Modules that build, train, evaluate, film, export, deploy or configure any task: none may branch
#: on the task's name (what differs per task is a field of its `Task`, or of its vian_jax/tasks/<task>/defaults.yaml).
TASK_FREE = ("learn.train", "learn.evaluate", "learn.video", "learn.runs", "learn.export", "learn.sim2sim", "learn.play",
             "sim.deploy", "config", "cli")


def _text_branches(path: Path, field: str, bare_names: tuple[str, ...] = ()) -> list[str]:
    """Lines of a module that compare ``field`` to text: `x.<field> == "..."`, `x.<field> in (...)`,
    `d["<field>"] != ...`, `d.get("<field>") == ...`, a bare name of ``bare_names`` compared so, and
    `match x.<field>: case "...":`."""

    def names_field(node: ast.expr) -> bool:
        if isinstance(node, ast.Name):
            return node.id in bare_names
        if isinstance(node, ast.Attribute):
            return node.attr == field
        if isinstance(node, ast.Subscript):
            return isinstance(node.slice, ast.Constant) and node.slice.value == field
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get":
            return bool(node.args) and isinstance(node.args[0], ast.Constant) and node.args[0].value == field
        return False

    def is_text(node: ast.expr) -> bool:
        if isinstance(node, ast.Constant):
            return isinstance(node.value, str)
        return isinstance(node, (ast.Tuple, ast.List, ast.Set)) and all(is_text(e) for e in node.elts)

    def text_pattern(node: ast.pattern) -> bool:
        if isinstance(node, ast.MatchValue):
            return is_text(node.value)
        return isinstance(node, ast.MatchOr) and any(text_pattern(p) for p in node.patterns)

    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(names_field(s) for s in sides) and any(is_text(s) for s in sides):
                found.append((node.lineno, f"{path.name}:{node.lineno}: {ast.unparse(node)}"))
        elif isinstance(node, ast.Match) and names_field(node.subject) and any(text_pattern(c.pattern) for c in node.cases):
            found.append((node.lineno, f"{path.name}:{node.lineno}: match {ast.unparse(node.subject)}"))
    return [line for _, line in sorted(found)]


def _task_name_branches(path: Path) -> list[str]:
    """`x.task == "..."`, `x.task in (...)`, `d.get("task") != "..."` and the like in a module: lines."""
    return _text_branches(path, "task")


def test_the_pipeline_modules_do_not_branch_on_the_task():
    files = module_files()
    found = [hit for mod in TASK_FREE for hit in _task_name_branches(files[f"{PACKAGE}.{mod}"])]
    assert not found, "task-specific branches (they belong in the task's folder, vian_jax/tasks/<task>/):\n" + "\n".join(found)


def test_the_branch_finder_sees_the_old_shapes(tmp_path):
    path = tmp_path / "m.py"
    path.write_text('if cfg.task == "backflip":\n    pass\nok = results.get("task") != "gait"\nx = c["task"] in ("a", "b")\n'
                    'fine = cfg.task\nalso_fine = tasks.get(cfg.task)\n')
    assert [h.split(": ", 1)[0] for h in _task_name_branches(path)] == ["m.py:1", "m.py:3", "m.py:4"]


# --------------------------------------------------------------------------------------------
# Scenes: registered once (vian_jax.sim.robot.scenes.SCENES), read from their records elsewhere.

#: The one module that may name scenes (tests/test_scenes.py checks it against vian_jax/conf/scene/).
SCENE_REGISTRY = "sim.robot.scenes"


def _scene_name_branches(path: Path) -> list[str]:
    """`cfg.scene == "steps"`, `scene in ("flat", "full")`, `variant != "steps"`, `d.get("scene") == ...`,
    `match scene: case "flat":` and the like in a module: lines. `scene` in any shape; `variant` as a bare
    name only (the loaders' parameter; `cfg.variant` is the reference's variant, not a scene)."""
    return _text_branches(path, "scene", bare_names=("scene", "variant"))


def test_no_module_but_the_scene_registry_branches_on_a_scene_name():
    """What differs per scene (its models, its box steps) is a field of its `Scene` record; every other
    module reads the record (`scenes.get(cfg.scene)`), so that a scene is one record and one yaml."""
    found = [hit for mod, path in module_files().items() if mod != f"{PACKAGE}.{SCENE_REGISTRY}"
             for hit in _scene_name_branches(path)]
    assert not found, ("scene-specific branches (they belong in the scene's record, vian_jax/sim/robot/scenes.py):\n"
                       + "\n".join(found))


def test_the_scene_branch_finder_sees_the_old_shapes(tmp_path):
    path = tmp_path / "m.py"
    path.write_text('if variant != "steps":\n    pass\nflag = scene == "steps"\n'
                    'ok = cfg.scene != "steps"\nif scene in ("flat", "full"):\n    pass\n'
                    'y = c["scene"] == "flat"\nz = d.get("scene") in ["flat"]\n'
                    'match cfg.scene:\n    case "flat" | "steps":\n        pass\n'
                    'fine = scenes.get(cfg.scene).terrain_steps\nalso_fine = cfg.variant == "rl"\n'
                    'still_fine = "scene" in env\nno_text = variant not in _FILES\n')
    assert [h.split(": ", 1)[0] for h in _scene_name_branches(path)] == [
        "m.py:1", "m.py:3", "m.py:4", "m.py:5", "m.py:7", "m.py:8", "m.py:9"]



#: What every task folder holds (vian_jax/tasks/<task>/), and what it may hold besides.
TASK_FILES = ("__init__.py", "env.py", "record.py", "defaults.yaml")
TASK_OPTIONAL = ("controller.py", "command.py")


def test_every_task_is_one_folder_registered_once():
    """vian_jax/tasks/ has one folder per registered task (NAMES, the one list of names), each with
    its env, its record, its Hydra defaults and nothing but its optional controller and commands;
    the record is its env's and its defaults agree with it."""
    import yaml

    from vian_jax import tasks
    from vian_jax.config import EvalConfig
    from vian_jax.sim import deploy
    from vian_jax.sim.envs.base import A1Env, A1EnvConfig

    folders = sorted(p.name for p in tasks.TASKS_DIR.iterdir() if p.is_dir() and p.name != "__pycache__")
    assert tasks.NAMES and sorted(tasks.NAMES) == folders, f"registered {tasks.NAMES}, task folders {folders}"
    for name in tasks.NAMES:
        folder = tasks.TASKS_DIR / name
        files = {p.name for p in folder.iterdir() if p.name != "__pycache__"}
        assert set(TASK_FILES) <= files <= {*TASK_FILES, *TASK_OPTIONAL}, f"vian_jax/tasks/{name}/: {sorted(files)}"
        task = tasks.get(name)
        assert task.name == name
        assert task.env_class.__module__ == task.config_class.__module__ == f"{PACKAGE}.tasks.{name}.env"
        assert issubclass(task.env_class, A1Env) and issubclass(task.config_class, A1EnvConfig)
        assert isinstance(tasks.default_config(name), task.config_class)
        assert all(callable(f) for f in (task.build_reference, task.index_reference, task.evaluate, task.format_table))
        assert task.eval_class is None or (issubclass(task.eval_class, EvalConfig)
                                            and task.eval_class.__module__ == f"{PACKAGE}.tasks.{name}.record")
        defaults = yaml.safe_load(tasks.defaults_path(name).read_text())
        assert defaults["task"] == name
        assert (defaults.get("reference") or {}).get("index") == task.reference_index, (
            f"vian_jax/tasks/{name}/defaults.yaml reference.index and its Task.reference_index differ")
        if task.deploy_controller is not None:  # the shared controller, or the folder's own
            module = deploy.controller_class(task.deploy_controller).__module__
            assert module in (f"{PACKAGE}.sim.deploy", f"{PACKAGE}.tasks.{name}.controller"), (name, module)
        assert ("controller.py" in files) == (task.deploy_controller or "").startswith(f"{PACKAGE}.tasks.{name}.controller:")
    assert tasks.NAMES == tuple(tasks.REGISTRY)


def test_a_task_folder_is_read_through_the_registry_only():
    """Adding a task touches no shared module: no module outside a task's folder imports one of its
    modules (the registry imports each record by name, `deploy.controller_class` a controller by the
    name its deploy file gives); inside the folder the env is read by the record and the commands;
    no `__init__` re-exports their classes."""
    from vian_jax import tasks

    graph = import_graph()
    for name in tasks.NAMES:
        folder = f"{PACKAGE}.tasks.{name}"
        for module, targets in graph.items():
            inside = module == folder or module.startswith(folder + ".")
            reached = {t for t in targets if t.startswith(folder + ".")}
            assert inside or not reached, f"{module} imports {sorted(reached)} of task {name}'s folder"
        assert graph[folder] == set(), f"vian_jax/tasks/{name}/__init__.py imports {sorted(graph[folder])}"


def test_the_task_folders_and_the_registry_load_no_jax():
    """The registry (read by the configuration for the tasks' Hydra defaults), a task folder's
    package and the backflip's deployed controller import neither JAX nor MuJoCo."""
    import subprocess
    import sys

    from vian_jax import tasks

    modules = ["vian_jax.tasks", *(f"vian_jax.tasks.{n}" for n in tasks.NAMES), "vian_jax.tasks.backflip.controller"]
    code = (f"import sys, {', '.join(modules)}; from vian_jax import config; config.register();"
            " print(sorted(m for m in ('jax', 'brax', 'mujoco') if m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]", proc.stdout


def test_the_configuration_names_no_task():
    """The registry is the one list of task names: vian_jax.config imports the registry alone (for the
    tasks' Hydra defaults: `tasks.register_defaults`), no task folder and no stage, and reads no task's
    files itself; a run's task is checked where the run is prepared."""
    from vian_jax import config as config_lib
    from vian_jax.learn import runs

    graph = import_graph()
    assert graph["vian_jax.config"] & {m for m in graph if m.startswith(("vian_jax.tasks", "vian_jax.learn", "vian_jax.sim"))} \
        == {"vian_jax.tasks"}, sorted(graph["vian_jax.config"])
    tree = ast.parse((ROOT / "config.py").read_text())
    reads = [ast.unparse(n) for n in ast.walk(tree) if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Div)
             and any(isinstance(side, ast.Constant) and side.value in ("task", "tasks") for side in (n.left, n.right))]
    assert not reads, f"vian_jax/config.py reads the tasks' Hydra defaults: {reads}"
    for bad, msg in (({"task": "pronk"}, r"task='pronk': expected one of gait, backflip"),
                     ({"task": "backflip", "reference": config_lib.ReferenceConfig(index="time")},
                      "plays its reference by cycle only")):
        with pytest.raises(ValueError, match=msg):
            runs.prepare(config_lib.TrainConfig(**bad))


def test_a_registered_name_without_its_folder_is_named(monkeypatch):
    from hydra.core.config_store import ConfigStore

    from vian_jax import tasks

    monkeypatch.setattr(tasks, "NAMES", (*tasks.NAMES, "pronk"))
    with pytest.raises(FileNotFoundError, match=r"tasks/pronk/defaults.yaml: task 'pronk' is registered .* no Hydra defaults"):
        tasks.register_defaults(ConfigStore.instance())


def test_a_registry_line_is_all_the_factories_need(monkeypatch):
    """A task added to the registry alone is what tasks.make, the env config and the printed table use."""
    import dataclasses

    from vian_jax import tasks
    from vian_jax.learn import evaluate
    from vian_jax.tasks.gait import record as gait

    pronk = dataclasses.replace(gait.TASK, name="pronk", format_table=lambda results: f"pronk table {results['x']}")
    monkeypatch.setitem(tasks.REGISTRY, "pronk", pronk)
    assert tasks.get("pronk") is pronk
    assert isinstance(tasks.default_config("pronk"), gait.TASK.config_class)
    assert evaluate.format_table({"task": "pronk", "x": 3}) == "pronk table 3"
    with pytest.raises(KeyError, match="unknown task 'hop'; registered: gait, backflip, pronk"):
        tasks.default_config("hop")


# --------------------------------------------------------------------------------------------
# The env config and the evaluation protocol: resolved once (vian_jax.learn.runs.resolved_env,
# resolved_eval), passed on as the task's objects.

#: The functions that may apply a mapping of fields to an env config or an evaluation protocol: the
#: appliers themselves, the env factory's keyword overrides, and the one place that reads each of a
#: run's `env` and `eval` fields.
ENV_MERGERS = {"sim.envs.base": {"apply_overrides"}, "config": {"typed_fields"}, "tasks": {"make"},
               "learn.runs": {"resolved_env", "resolved_eval"}}


def _env_merges(path: Path, allowed: set[str] = frozenset()) -> list[str]:
    """Lines outside the functions `allowed` that merge fields onto an env config or an evaluation
    protocol: a call of `apply_overrides` or `typed_fields` (or a `_merge` helper), or a read of an
    `env` or `eval` attribute as a mapping (`dict(cfg.env)`, `{**cfg.env}`, `cfg.eval.items()`,
    `cfg.env["sim_dt"]`)."""

    def is_env(node: ast.expr) -> bool:
        return isinstance(node, ast.Attribute) and node.attr in ("env", "eval")

    def merges(node: ast.AST) -> bool:
        if isinstance(node, ast.Call):
            name = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if name in ("apply_overrides", "typed_fields", "_merge"):
                return True
            if name == "dict" and any(is_env(a) for a in node.args):
                return True
            if isinstance(node.func, ast.Attribute) and is_env(node.func.value) and name in ("items", "keys", "values", "get"):
                return True
        if isinstance(node, ast.Dict) and any(k is None and is_env(v) for k, v in zip(node.keys, node.values)):
            return True
        return isinstance(node, ast.Subscript) and is_env(node.value)

    found = []

    def visit(node: ast.AST, function: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)) and function is None else function
            if merges(child) and inner not in allowed:
                found.append((child.lineno, f"{path.name}:{child.lineno}: {ast.unparse(child)}"))
            visit(child, inner)

    visit(ast.parse(path.read_text(), str(path)), None)
    return [line for _, line in sorted(found)]


def test_no_module_merges_the_env_fields_again():
    """A run's `env` is applied to its task's config dataclass in one function (runs.resolved_env), its
    `eval` to its task's protocol dataclass in one other (runs.resolved_eval); everything after them
    (the env factory, the evaluation and its env, the C engine, the --help page) takes those objects."""
    found = [hit for mod, path in module_files().items()
             for hit in _env_merges(path, ENV_MERGERS.get(mod.removeprefix(PACKAGE + "."), set()))]
    assert not found, "env or eval fields merged outside vian_jax.learn.runs.resolved_env/resolved_eval:\n" + "\n".join(found)


def test_the_merge_finder_sees_the_old_shapes(tmp_path):
    path = tmp_path / "m.py"
    path.write_text("def make_env(cfg):\n    return base.apply_overrides(default, dict(cfg.env), 'env')\n"
                    "def eval_env(cfg, extra):\n    return _merge(dict(cfg.env), extra)\n"
                    "x = {**cfg.env, 'scene': 'flat'}\ny = cfg.env['sim_dt']\nz = cfg.env.get('scene')\n"
                    "def resolved_env(cfg):\n    return base.apply_overrides(default, dict(cfg.env), 'env')\n"
                    "fine = make(cfg.task, config=cfg.env)\nalso_fine = env.config.scene\n"
                    "ev = config.typed_fields(GaitEvalConfig, cfg.eval, 'eval')\nn = cfg.eval['num_trials']\n"
                    "fine_too = cfg.eval.num_trials\n")
    assert [h.split(": ", 1)[0] for h in _env_merges(path, {"resolved_env"})] == [
        "m.py:2", "m.py:2", "m.py:4", "m.py:4", "m.py:5", "m.py:6", "m.py:7", "m.py:12", "m.py:13"]


@pytest.mark.parametrize("modules", [("vian_jax.learn.runs",),
                                     ("vian_jax.motion", "vian_jax.sim", "vian_jax.learn", "vian_jax.config", "vian_jax.sim.deploy")],
                         ids=["runs", "stage-folders"])
def test_the_run_folder_module_loads_neither_jax_nor_mujoco(modules):
    """vian_jax.learn.runs sits under every command; importing it, and the stage folders (whose
    `__init__` names their modules without importing them), must stay cheap (the --help pages)."""
    import subprocess
    import sys

    code = f"import sys, {', '.join(modules)}; print(sorted(m for m in ('jax', 'brax', 'mujoco') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]", proc.stdout
