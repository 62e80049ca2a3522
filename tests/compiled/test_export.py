"""`dlcc codegen`'s export (`compiled.export`): the generated library, header, Makefile and example main.c build
with the warnings as errors and print the evaluator's m_load."""

from __future__ import annotations

import shutil
import subprocess

import pytest
from compiled_io import (
    fresh_memo,  # noqa: F401 (autouse: a clean memo for every test)
    needs_cc,
)

from dlcc_sym.cli import main as cli_main
from dlcc_sym.compiled import build
from dlcc_sym.pipeline.evaluate import evaluate


@needs_cc
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_exported_example_builds_and_prints_m_load(cases, name, tmp_path):
    out = tmp_path / "export"
    assert cli_main(["codegen", "--out", str(out), "--case", name]) == 0
    for f in ("dlcc_model.c", "dlcc_model.h", "main.c", "Makefile", "CMakeLists.txt"):
        assert (out / f).exists()
    cc = build.find_compiler()
    made = subprocess.run([cc, "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(out / "example"), str(out / "main.c"),
                           str(out / "dlcc_model.c"), "-lm"], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    run = subprocess.run([str(out / "example")], capture_output=True, text=True, check=True)
    values = dict(line.split(" ", 1) for line in run.stdout.splitlines())
    c = cases[name]
    result = evaluate(c.robot, c.task, c.redundancy, c.options)
    assert float(values["m_load_kg"]) == pytest.approx(result.m_load, rel=1e-12)
    assert int(values["limiting_k"]) == result.capacity.limiting.k
    assert int(values["limiting_column"]) == result.capacity.limiting.joint
    assert values["limiting"] == result.capacity.limiting.joint_name


@needs_cc
@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_exported_makefile(cases, tmp_path):
    out = tmp_path / "export"
    assert cli_main(["codegen", "--out", str(out)]) == 0
    make = subprocess.run(["make", "-C", str(out)], capture_output=True, text=True)
    assert make.returncode == 0, make.stderr
    assert "warning" not in make.stderr
    assert (out / "libdlcc_model.so").exists()


@needs_cc
def test_export_from_a_config_builds_and_agrees(tmp_path, capsys):
    """`dlcc codegen CONFIG` exports that config's model; its example (make's `example` target: the whole Makefile
    is test_exported_makefile's) prints the m_load that `dlcc run` computes."""
    from pathlib import Path

    from dlcc_sym.io import config

    path = Path(__file__).resolve().parents[2] / "examples" / "three_link.toml"
    assert cli_main(["codegen", str(path), "--out", str(tmp_path / "c")]) == 0
    subprocess.run(["make", "-s", "-C", str(tmp_path / "c"), "example"], check=True, capture_output=True)
    out = subprocess.run([str(tmp_path / "c" / "example")], check=True, capture_output=True, text=True).stdout
    printed = float(out.split()[1])
    capsys.readouterr()
    expected = config.run(config.load(path)).m_load
    assert printed == pytest.approx(expected, rel=1e-12)


@needs_cc
def test_the_exported_example_names_a_support_column(tmp_path, capsys):
    """footprint.toml binds at traction_left, capacity column 11 of its 3-link arm: the example printed
    "limiting_joint 11", a joint the arm does not have. It prints the column's name, as `dlcc run` does."""
    from pathlib import Path

    from dlcc_sym.io import config

    path = Path(__file__).resolve().parents[2] / "examples" / "footprint.toml"
    assert cli_main(["codegen", str(path), "--out", str(tmp_path / "c")]) == 0
    cc = build.find_compiler()
    c = tmp_path / "c"
    made = subprocess.run([cc, "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(c / "example"), str(c / "main.c"),
                           str(c / "dlcc_model.c"), "-lm"], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    out = subprocess.run([str(c / "example")], check=True, capture_output=True, text=True).stdout
    values = dict(line.split(" ", 1) for line in out.splitlines())
    capsys.readouterr()
    lim = config.run(config.load(path)).capacity.limiting
    assert lim.joint_name.startswith("traction") and lim.joint > 5
    assert values["limiting"] == lim.joint_name and int(values["limiting_column"]) == lim.joint
    assert "limiting_joint" not in values
