"""The documentation says what the code does: the site builds with warnings as errors, every Python example of the
README and of docs/ runs as written and prints what the page shows, the README's numbers are the generated
report's, the generated reports are what their JSON renders to, and the command reference names what the parser
has."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```\n", re.M | re.S)


def python_blocks(text: str) -> list[tuple[int, str, str | None]]:
    """Each ```python block of a page: (its first line, its code, the ```text block right after it or None)."""
    fences = list(FENCE.finditer(text))
    blocks = []
    for i, f in enumerate(fences):
        if f.group(1) != "python":
            continue
        after = fences[i + 1] if i + 1 < len(fences) else None
        shown = (after.group(2) if after is not None and after.group(1) == "text"
                 and not text[f.end():after.start()].strip() else None)
        blocks.append((text.count("\n", 0, f.start()) + 2, f.group(2), shown))
    return blocks


MARK = "--- dlcc docs block {} ---"


def page_script(page: Path) -> str:
    """The page's Python blocks as one script, in the order the page shows them, each block's output marked (only
    in the main process: a worker that imports the script prints nothing)."""
    parts = []
    for i, (line, code, _) in enumerate(python_blocks(page.read_text())):
        parts.append(f'if __name__ == "__main__":\n    print({MARK.format(i)!r}, flush=True)\n'
                     f"# {page.relative_to(ROOT)}, line {line}\n{code}")
    return "\n".join(parts)


def test_python_blocks_pair_code_with_its_output():
    text = "a\n```python\nprint(1)\n```\n\n```text\n1\n```\n```python\nx = 2\n```\n```bash\nls\n```\n"
    assert python_blocks(text) == [(3, "print(1)\n", "1\n"), (10, "x = 2\n", None)]


@pytest.mark.parametrize("page", [p for p in PAGES if python_blocks(p.read_text())],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_python_example_runs_as_written(page, tmp_path):
    """The page's examples run as one script in a fresh interpreter, from a directory holding a copy of
    examples/ (what the examples read), and each prints what the ```text block after it shows."""
    shutil.copytree(ROOT / "examples", tmp_path / "examples", ignore=shutil.ignore_patterns("*_out", "*_optim"))
    script = tmp_path / f"{page.stem}_examples.py"
    script.write_text(page_script(page))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, script.name], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, f"{page.name}'s examples failed:\n{done.stderr[-3000:]}"
    printed = re.split(r"^" + MARK.format(r"\d+") + r"\n", done.stdout, flags=re.M)[1:]
    blocks = python_blocks(page.read_text())
    assert len(printed) == len(blocks)
    for (line, _, shown), out in zip(blocks, printed, strict=True):
        if shown is not None:
            assert out == shown, f"{page.name}, the example at line {line} printed\n{out}\nbut the page shows\n{shown}"


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    """`mkdocs build --strict`: every page in the navigation, every link and anchor found, every docstring of the
    API reference parsed (a broken one is a warning, so an error here)."""
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("evaluate", "evaluate_many", "Robot", "Task", "Redundancy", "Options", "Result"):
        assert f'id="dlcc_sym.{name}"' in api, f"the API reference has no entry for {name}"
    assert (tmp_path / "site" / "reports" / "paper" / "index.html").is_file()


def fenced(text: str, lang: str) -> list[str]:
    return [m.group(2) for m in FENCE.finditer(text) if m.group(1) == lang]


def test_readme_quick_start_is_what_ci_runs():
    """Two commands: the first installs and runs the paper's cases, the second installs the test extra and runs the
    tests; .ci/run runs exactly that second command."""
    quick = fenced((ROOT / "README.md").read_text(), "bash")[0].strip().splitlines()
    assert quick == ["pip install . && dlcc paper", "pip install '.[test]' && python -m pytest -q -n 2"]
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.lstrip().startswith("#")]
    assert ci[-1] == quick[-1], "the README's test command is not the one .ci/run runs"


def test_readme_paper_table_is_the_generated_report():
    """The README shows `dlcc paper`'s printout; every number in it is reports/paper/results.json's (written by the
    same command), so the README cannot drift from what the code computes."""
    block = fenced((ROOT / "README.md").read_text(), "")[0]
    report = json.loads((ROOT / "reports" / "paper" / "results.json").read_text())
    cases = {c["name"]: c for c in report["cases"]}
    rows = [line.split() for line in block.splitlines() if line.split() and line.split()[0] in cases]
    assert [r[0] for r in rows] == list(cases)
    for r in rows:
        c = cases[r[0]]
        lim = c["limiting"]
        assert r[1] == f"{c['m_load_kg']:.3f}" and r[2] == lim["joint_name"] and r[3] == str(lim["k"])
        assert r[4] == f"{lim['t']:.3f}" and " ".join(r[5:7]) == "({:.3f}, {:.3f})".format(*lim["ee_xy"])
        paper = report["paper_values_kg"].get(r[0])
        assert r[7] == (f"{paper:.3f}" if paper is not None else "-")


def test_generated_reports_are_what_their_json_renders_to():
    """reports/bench.md and reports/study_bench.md are written by their commands from the JSON beside them, never
    by hand: rendering that JSON again gives the same bytes."""
    from benchmarks import evaluator, sweep

    for render, name in ((evaluator.markdown, "bench"), (sweep.markdown, "study_bench")):
        rep = json.loads((ROOT / "reports" / f"{name}.json").read_text())
        assert (ROOT / "reports" / f"{name}.md").read_text() == render(rep), f"reports/{name}.md"


def test_command_reference_names_every_command_and_shared_option():
    """docs/commands.md's table has a row per subcommand of the parser, and each shared option's list of commands
    is the parser's."""
    from dlcc_sym.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = (ROOT / "docs" / "commands.md").read_text()
    rows = re.findall(r"^\| `dlcc (\w+)", text, re.M)
    assert sorted(rows) == sorted(sub.choices)
    readme = re.findall(r"^\| `dlcc (\w+)", (ROOT / "README.md").read_text(), re.M)
    assert sorted(readme) == sorted(sub.choices)
    for option in ("--json", "--no-plots", "--quiet"):
        listed = re.search(rf"^- `{option}[^`]*`: [^(]*\(([^)]*)\)", text, re.M)
        assert listed is not None, option
        have = {name for name, p in sub.choices.items() if any(option in a.option_strings for a in p._actions)}
        assert set(re.findall(r"`(\w+)`", listed.group(1))) == have, option


SHOWN_ERRORS = [  # config.md's error lines, each from one edit of a shipped example
    ("paper_case1.toml", "mass = 50.0", "mas = 50.0"),
    ("paper_case1.toml", "{ length = 0.5, mass = 5.0 },\n]", "{ length = 0.5, mass = -5.0 },\n]"),
    ("paper_case1.toml", "{ x_e = 1.5, y_e = 0.75,", "{ x_e = 2.5, y_e = 0.75,"),
    ("custom_constraint.toml", 'expression = "hypot(x_e - x_f, y_e - y_f)"', 'expression = "thta0 + 1"'),
]


@pytest.mark.parametrize(("example", "old", "new"), SHOWN_ERRORS, ids=[e[2] for e in SHOWN_ERRORS])
def test_config_page_shows_the_errors_dlcc_prints(example, old, new, tmp_path, capsys):
    from dlcc_sym import cli

    text = (ROOT / "examples" / example).read_text()
    assert old in text
    path = tmp_path / example
    path.write_text(text.replace(old, new, 1))
    assert cli.main(["check", str(path)]) == 2
    printed = capsys.readouterr().err.strip()
    shown = fenced((ROOT / "docs" / "config.md").read_text(), "")
    assert any(printed in block.splitlines() for block in shown), f"docs/config.md does not show\n{printed}"


WORK_WORDS = re.compile(r"\b(sessions?|helpers?|agents?|the lead|(issue|item|goal) \d+|(first|second|last) round)\b",
                        re.I)
COMMIT = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d{2})[0-9a-f]{7,40}\b")


def test_the_docs_speak_of_the_code_not_of_how_it_was_made():
    """The README, the docs, the examples' README and the generated reports name no work sessions, issue or item
    numbers and no commit hashes: history is in git."""
    found = []
    for page in [*PAGES, ROOT / "examples" / "README.md", *sorted((ROOT / "reports").glob("*.md"))]:
        for n, line in enumerate(page.read_text().splitlines(), 1):
            for m in (*WORK_WORDS.finditer(line), *COMMIT.finditer(line)):
                found.append(f"{page.relative_to(ROOT)}:{n}: {m.group(0)!r}")
    assert not found, "\n".join(found)


CODE_WORK_WORDS = re.compile(r"\b((issue|item|goal)s? #?\d+|a review)\b", re.I)
"""In source and tests "session" is pytest's scope and a process group's, so only these."""


def test_the_code_and_the_tests_speak_of_the_code_not_of_how_it_was_made():
    """Docstrings, comments and test names in the packages, the tests and the examples name no issue, item or goal
    numbers and no reviews (a test's section headers said "item 6: --debug")."""
    found = []
    for top in ("dlcc_sym", "optim", "benchmarks", "tests", "examples"):
        for path in sorted((ROOT / top).rglob("*")):
            if path.suffix not in (".py", ".c", ".h", ".toml") or path == Path(__file__).resolve():
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                found += [f"{path.relative_to(ROOT)}:{n}: {m.group(0)!r}" for m in CODE_WORK_WORDS.finditer(line)]
    assert not found, "\n".join(found)


NAMED_BY_USER = {"locked"}
"""Tables whose keys are the user's names (joints), not schema keys."""


def json_keys(value: object) -> set[str]:
    """Every key of a JSON document, nested ones too."""
    keys: set[str] = set()
    if isinstance(value, dict):
        for k, v in value.items():
            keys |= {k} | (set() if k in NAMED_BY_USER else json_keys(v))
    elif isinstance(value, list):
        for v in value:
            keys |= json_keys(v)
    return keys


def test_results_page_documents_every_key_results_json_has():
    """docs/results.md names every key that results.json writes: for a planar arm on a footprint with traction
    (balance, support), for a URDF arm (its assumptions), each on a short grid, paper Case 1 with its guaranteed
    load over tolerances, and along a given joint trajectory (paper Case 1's own motion)."""
    import dataclasses

    from dlcc_sym import LinkTolerance, Tolerance, Uncertainty, evaluate_motion, guaranteed
    from dlcc_sym.io import config
    from dlcc_sym.io.report import result_dict
    from dlcc_sym.model.joint_trajectory import from_arrays

    page = (ROOT / "docs" / "results.md").read_text()
    documented = set(re.findall(r"`([A-Za-z_][A-Za-z0-9_]*)`", page))
    missing = set()
    for example in ("footprint.toml", "panda_on_base.toml"):
        case = config.load(ROOT / "examples" / example)
        short = dataclasses.replace(case, task=dataclasses.replace(case.task, grid=4))
        missing |= json_keys(result_dict(config.run(short))) - documented
    path = config.run(config.load(ROOT / "examples" / "paper_case1.toml"))
    box = Uncertainty(links=LinkTolerance(mass=Tolerance(0.1), com=Tolerance(0, 0.01)),
                      per_link=((2, LinkTolerance(inertia=Tolerance(0.1))),), ee_mass=Tolerance(0.1),
                      base_mass=Tolerance(0.1), base_inertia=Tolerance(0.1), stall_torque=Tolerance(0.05),
                      no_load_speed=Tolerance(0.05))
    missing |= json_keys(result_dict(path, guaranteed(path, box))) - documented
    motion = from_arrays(path.robot, path.motion.t, path.motion.q)
    missing |= json_keys(result_dict(evaluate_motion(path.robot, motion, path.options))) - documented
    missing -= {"right", "left"}  # the wheel motors' two tables, named in words
    assert not missing, "docs/results.md does not document: " + ", ".join(sorted(missing))


def test_load_torque_threshold_is_documented_with_its_value():
    from dlcc_sym.limits.limits import LOAD_TORQUE_EPS

    for doc in ("docs/method.md", "docs/design.md"):
        text = (ROOT / doc).read_text()
        assert f"LOAD_TORQUE_EPS` = {LOAD_TORQUE_EPS:g}" in text or f"LOAD_TORQUE_EPS`·T_s = {LOAD_TORQUE_EPS:g}" \
            in text, doc
