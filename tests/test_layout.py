"""The layout shows the architecture: each module of `dlcc_sym`, `optim` and `benchmarks` belongs to a stage,
imports only from its own stage or earlier ones, and no modules import each other in a circle (imports inside
functions count too; imports under ``if TYPE_CHECKING:`` do not, they never run). No module is longer than
MAX_MODULE_LINES and no function longer than MAX_FUNCTION_LINES, but for those the allowlist names."""

from __future__ import annotations

import ast
import re
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STAGES = (
    ("errors", "jsonable"),  # and the JSON numbers every report writes
    ("model",),  # what the robot is and how it may move
    ("spatial",),  # a URDF arm's model: the chain, its Newton–Euler, its arm kind (a Robot asks its urdf for it)
    ("limits",),  # every limit as an object, from the model's per-point quantities
    ("chain",),  # Structure/Model: the model and the limits as named CasADi Functions
    ("compiled",),  # the chain generated to C, built, cached, called
    ("pipeline",),  # resolve the motion, reduce the capacity
    ("reference",),  # independent implementations the tests and the benchmark check against
    ("io",),  # configs, expressions, presets, reports
    ("plots",),
    ("optim",),  # the optimiser, a layer above dlcc_sym's stages
    ("study",),  # design studies (a sweep may run the optimiser)
    ("api",),  # dlcc_sym/__init__.py, the public API
    ("benchmarks",),  # the measurements of `dlcc bench` and `dlcc sweep --bench`, a layer above the package
    ("cli",),  # the top floor
)
RANK = {name: i for i, names in enumerate(STAGES) for name in names}
TOP = ("dlcc_sym", "optim", "benchmarks")
"""The packages whose modules the checks below read."""
KNOWN_LATE: set[tuple[str, str]] = set()
"""To be removed: the task (path_duration) moves out of the pipeline stage."""


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    files = [p for top in TOP for p in (ROOT / top).rglob("*.py")]
    return {module_name(p): p for p in files}


def stage(module: str) -> str:
    parts = module.split(".")
    if parts[0] in ("optim", "benchmarks"):
        return parts[0]
    if module == "dlcc_sym":
        return "api"
    name = parts[1]
    if name not in RANK:
        raise AssertionError(f"{module}: not in a stage; add dlcc_sym/{name} to STAGES in tests/test_layout.py")
    return name


def _type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imported(module: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of dlcc_sym, optim and benchmarks that `module` imports."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _type_checking(node):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.split(".")[0] in TOP)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            if source.split(".")[0] in TOP:
                for a in node.names:  # `from pkg import submodule` imports the submodule
                    out.add(f"{source}.{a.name}" if f"{source}.{a.name}" in known else source)
        for field in ("body", "orelse", "handlers", "finalbody", "cases"):  # statements only: imports are statements
            for child in getattr(node, field, ()):
                visit(child)

    visit(ast.parse(path.read_text()))
    out.discard(module)
    return out


@cache
def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imported(name, path, known) & set(known) for name, path in known.items()}


def test_every_module_imports_only_its_own_stage_or_earlier():
    wrong = []
    for module, targets in graph().items():
        for target in targets:
            if RANK[stage(target)] > RANK[stage(module)] and (module, target) not in KNOWN_LATE:
                wrong.append(f"{module} ({stage(module)}) imports {target} ({stage(target)})")
    assert not wrong, "imports from a later stage:\n" + "\n".join(sorted(wrong))


@cache
def bound_names(path: Path) -> set[str]:
    """The names a module binds at its top level (definitions, assignments, imports), under TYPE_CHECKING too."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            out.add(node.name)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            out |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
    return out


def missing_imports(module: str, path: Path, known: dict[str, Path]) -> list[str]:
    """`from X import y` statements of `module` (inside functions too) where X is ours and y is neither a module
    of ours nor a name X binds: an import that fails when it runs (a function-level one only when it is reached)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            if source.split(".")[0] not in TOP:
                continue
            if source not in known:
                out.append(f"{module}: from {source} import ...")
                continue
            names = bound_names(known[source])
            out += [f"{module}: from {source} import {a.name}" for a in node.names
                    if f"{source}.{a.name}" not in known and a.name not in names and not a.name.startswith("__")
                    and a.name != "*"]
        elif isinstance(node, ast.Import):
            out += [f"{module}: import {a.name}" for a in node.names
                    if a.name.split(".")[0] in TOP and a.name not in known]
    return out


def test_every_import_of_ours_finds_what_it_names():
    """In the packages and in the tests."""
    known = modules()
    tests = {p.relative_to(ROOT).as_posix(): p for p in (ROOT / "tests").rglob("*.py")}
    missing = [m for name, path in (known | tests).items() for m in missing_imports(name, path, known)]
    assert not missing, "imports of modules or names that do not exist:\n" + "\n".join(sorted(missing))


def find_circle(edges: dict[str, set[str]]) -> list[str] | None:
    """A circle of imports (its modules, the first repeated at the end), or None."""
    state: dict[str, int] = {}  # 1 on the path, 2 done
    path: list[str] = []

    def walk(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (circle := walk(nxt)):
                return circle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(edges):
        if node not in state and (circle := walk(node)):
            return circle
    return None


def test_no_import_circle():
    circle = find_circle(graph())
    assert circle is None, "import circle: " + " -> ".join(circle or ())


def test_the_checker_sees_a_late_import_and_a_circle(tmp_path):
    """The checks above can fail: a model module importing the pipeline inside a function is seen, so is a model
    module importing the spatial arm's, a circle of three modules, and function-level imports of a module or a name
    that is not there."""
    path = tmp_path / "kinematics.py"
    path.write_text("def f():\n    from ..pipeline.evaluate import evaluate\n")
    known = {"dlcc_sym.pipeline.evaluate": path}
    assert imported("dlcc_sym.model.kinematics", path, known) == {"dlcc_sym.pipeline.evaluate"}
    assert RANK[stage("dlcc_sym.pipeline.evaluate")] > RANK[stage("dlcc_sym.model.kinematics")]
    assert RANK[stage("dlcc_sym.spatial.kind")] > RANK[stage("dlcc_sym.model.robot")]  # the model never imports spatial
    assert find_circle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert find_circle({"a": {"b"}, "b": {"c"}, "d": {"a", "c"}}) is None
    path.write_text("def f():\n    from optim import bench\n    from ..io.config import load, _gone\n")
    known = {"optim": ROOT / "optim" / "__init__.py", "dlcc_sym.io.config": ROOT / "dlcc_sym" / "io" / "config.py"}
    assert missing_imports("dlcc_sym.model.kinematics", path, known) == [
        "dlcc_sym.model.kinematics: from optim import bench",
        "dlcc_sym.model.kinematics: from dlcc_sym.io.config import _gone"]


def test_design_notes_layout_names_every_module():
    """docs/design.md's Layout section lists each sub-package and module (the docs match the tree)."""
    text = (ROOT / "docs" / "design.md").read_text()
    layout = text[text.index("## Layout"):]
    layout = layout[: layout.index("\n## ")] if "\n## " in layout else layout
    missing = []
    for name, path in modules().items():
        leaf = path.parent.name if path.name == "__init__.py" else path.stem
        if leaf in ("__main__", "dlcc_sym"):
            continue
        word = rf"\b{leaf}/" if path.name == "__init__.py" else rf"\b{leaf}\b"
        if not re.search(word, layout):
            missing.append(name)
    assert not missing, "docs/design.md's Layout section does not name: " + ", ".join(sorted(missing)) + " (add them)"


def mirrors(stem: str, folder: str, names: set[str]) -> bool:
    """Whether test file `stem` in tests/`folder` is named for one of `names` (the modules of its sub-package, and
    in tests/cli the commands): test_<name>, test_<name>_<aspect>, or with the sub-package's name in front
    (test_<folder>_<name>...) where two packages have a module of that name (pytest imports test files by their bare
    names, so tests/study/test_study_run.py sits beside tests/cli/test_run.py)."""
    x = stem.removeprefix("test_")
    return any(x == m or x.startswith(f"{m}_") or x == f"{folder}_{m}" or x.startswith(f"{folder}_{m}_")
               for m in names)


def test_tests_mirror_the_modules_and_the_commands():
    """Each test file is tests/<sub-package>/test_<module>.py for a module of that sub-package of dlcc_sym (or of
    optim, or benchmarks), or tests/cli/test_<command>.py for a dlcc command (`mirrors`). Only the checks of the
    whole (this file, the regression pin, the documentation) sit at the top."""
    from dlcc_sym.cli import build_parser

    parser = build_parser()
    commands = set(next(a for a in parser._actions if a.dest == "command").choices)
    folders = {p.parent.name: p.parent for p in (ROOT / "dlcc_sym").glob("*/__init__.py")}
    folders |= {"optim": ROOT / "optim", "benchmarks": ROOT / "benchmarks"}
    wrong = []
    for path in sorted((ROOT / "tests").rglob("test_*.py")):
        folder = path.parent.relative_to(ROOT / "tests").as_posix()
        if folder == "." and path.name in ("test_layout.py", "test_regression.py", "test_docs.py"):
            continue
        names = {m.stem for m in folders[folder].glob("*.py") if m.stem != "__init__"} if folder in folders else set()
        if not mirrors(path.stem, folder, names | (commands if folder == "cli" else set())):
            wrong.append(path.relative_to(ROOT).as_posix())
    assert not wrong, ("test files named for no module of their sub-package (nor, in tests/cli/, a command): "
                       + ", ".join(wrong) + "; name each for what it tests (tests/<sub-package>/test_<module>.py)")


def test_test_files_have_names_of_their_own():
    """pytest imports a test file by its bare name (the folders are not packages): two of one name cannot both be
    collected."""
    seen: dict[str, list[str]] = {}
    for path in (ROOT / "tests").rglob("*.py"):
        if path.name != "conftest.py":
            seen.setdefault(path.name, []).append(path.relative_to(ROOT).as_posix())
    twice = sorted(" and ".join(sorted(v)) for v in seen.values() if len(v) > 1)
    assert not twice, "test files of one name: " + "; ".join(twice) + " (name one test_<package>_<module>.py)"


def test_the_mirror_rule_refuses_a_name_of_no_module():
    names = {"run", "report", "config"}
    assert mirrors("test_run", "cli", names) and mirrors("test_config_urdf", "io", names)
    assert mirrors("test_study_run", "study", names) and not mirrors("test_study_run", "cli", names)
    assert not mirrors("test_speed", "pipeline", names) and not mirrors("test_runner", "cli", names)


MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120
TOO_LONG_FOR_NOW: set[str] = set()
"""Modules (path) and functions (path:qualified name) still over the limits: this set only shrinks (an entry that no
longer offends fails the test below, so that it is taken out)."""


def too_long(path: Path) -> list[tuple[str, int]]:
    """(what, lines) for `path` itself if over MAX_MODULE_LINES and for each function (methods and nested functions
    too, by qualified name, e.g. ``Table.number``) over MAX_FUNCTION_LINES; a function's lines run from its `def` to
    its last line, docstring included."""
    text = path.read_text()
    rel = path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.name
    out = [(rel, len(text.splitlines()))] if len(text.splitlines()) > MAX_MODULE_LINES else []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    length = child.end_lineno - child.lineno + 1
                    if length > MAX_FUNCTION_LINES:
                        out.append((f"{rel}:{name}", length))
                visit(child, name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(text), "")
    return out


def test_no_module_or_function_is_too_long():
    found = {what: lines for path in modules().values() for what, lines in too_long(path)}
    new = sorted(f"{what} ({lines} lines)" for what, lines in found.items() if what not in TOO_LONG_FOR_NOW)
    assert not new, (f"over {MAX_MODULE_LINES} lines a module or {MAX_FUNCTION_LINES} a function (split it by "
                     "concern):\n" + "\n".join(new))
    gone = sorted(TOO_LONG_FOR_NOW - set(found))
    assert not gone, "no longer too long: take out of TOO_LONG_FOR_NOW in tests/test_layout.py: " + ", ".join(gone)


def test_the_size_check_sees_a_long_method_and_a_long_module(tmp_path):
    path = tmp_path / "long.py"
    body = "".join(f"        x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    path.write_text("class A:\n    def f(self):\n" + body + "\n" * MAX_MODULE_LINES)
    assert too_long(path) == [("long.py", MAX_FUNCTION_LINES + 2 + MAX_MODULE_LINES), ("long.py:A.f",
                                                                                        MAX_FUNCTION_LINES + 1)]
    path.write_text("def g():\n" + "    pass\n" * (MAX_FUNCTION_LINES - 1))
    assert too_long(path) == []
