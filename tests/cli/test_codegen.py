"""`dlcc codegen`: a config and --case together are one clear error; a config's continuous torque is counted by
the exported example."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from conftest import dlcc

from dlcc_sym.compiled import build

ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "examples"


def test_codegen_case_with_a_config_is_an_error(tmp_path, capsys):
    out = tmp_path / "c"
    rc, _, err = dlcc("codegen", "--out", out, "--case", "case2", EXAMPLES / "three_link.toml", capsys=capsys)
    assert rc == 2
    assert err.startswith("dlcc: error: --case:") and len(err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.skipif(not build.find_compiler(), reason="no C compiler")
@pytest.mark.parametrize("continuous, binds", [("[20.0, 12.0]", True), ("[60.0, 60.0]", False)])
def test_codegen_example_counts_the_continuous_torque(tmp_path, capsys, continuous, binds):
    """A config with continuous torques and dwells: the exported example (built with the warnings as errors)
    prints the m_load `dlcc run` computes, with the continuous torque binding (joint 1's RMS, below the per-point
    62.097 kg) and not (then the same limiting point as dlcc run), and nothing on stderr."""
    from conftest import write

    from dlcc_sym.io import config

    text = (EXAMPLES / "paper_case1.toml").read_text().replace(
        "arm = { stall_torque = 63.22, no_load_speed = 3.5 }",
        f"arm = {{ stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = {continuous} }}\ndwell = [1.0, 2.0]")
    path, c = write(tmp_path, text), tmp_path / "c"
    rc, _, err = dlcc("codegen", path, "--out", c, capsys=capsys)
    assert rc == 0 and err == ""
    made = subprocess.run([build.find_compiler(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(c / "example"),
                           str(c / "main.c"), str(c / "dlcc_model.c"), "-lm"], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    out = subprocess.run([str(c / "example")], check=True, capture_output=True, text=True).stdout
    values = dict(line.split(" ", 1) for line in out.splitlines())
    result = config.run(config.load(path))
    cont = result.capacity.path("continuous_torque")
    assert float(values["m_load_kg"]) == pytest.approx(result.m_load, rel=1e-12, abs=0)
    if binds:
        assert result.capacity.limiting is None and cont.binding == 0 and result.m_load < 62.0
        assert values["limiting"] == "joint1 RMS" and values["limiting_column"] == "1"
        assert "limiting_k" not in values
    else:
        lim = result.capacity.limiting
        assert cont.m_hi > result.m_load and lim is not None
        assert values["limiting"] == lim.joint_name and int(values["limiting_k"]) == lim.k


@pytest.mark.skipif(not build.find_compiler(), reason="no C compiler")
def test_codegen_says_which_entries_leave_the_continuous_torque_out(tmp_path, capsys):
    """Case 1 with continuous torques 20 and 12 N·m and dwells [1, 2] s, where joint 1's RMS decides: the exported
    dlcc_many (one design, called here from the example's own inputs) gives the load without the continuous torque,
    the robot's evaluated without it, above dlcc_continuous's, which is dlcc run's. dlcc codegen says so in one line
    naming the entries and both loads, and the header says it; neither did before (a user of dlcc_many got the
    per-point 62.097 kg for a robot that carries 56.373 kg)."""
    import dataclasses
    import re

    from conftest import write

    from dlcc_sym import evaluate
    from dlcc_sym.io import config

    text = (EXAMPLES / "paper_case1.toml").read_text().replace(
        "arm = { stall_torque = 63.22, no_load_speed = 3.5 }",
        "arm = { stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = [20.0, 12.0] }\ndwell = [1.0, 2.0]")
    path, c = write(tmp_path, text), tmp_path / "c"
    rc, out, _ = dlcc("codegen", path, "--out", c, capsys=capsys)
    case = config.load(path)
    with_rms = config.run(case).m_load
    bare = dataclasses.replace(case.robot, continuous_torque=None, dwell=(0.0, 0.0))
    alone = evaluate(bare, case.task, case.redundancy, case.options).m_load
    assert rc == 0 and with_rms < alone
    notes = [line for line in out.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and f"{with_rms:.6g} kg" in notes[0] and f"{alone:.6g} kg" in notes[0]
    assert all(name in notes[0] for name in ("dlcc_capacity", "dlcc_reduce", "dlcc_many", "dlcc_reduce_lanes"))
    assert "Only dlcc_continuous counts it" in (c / "dlcc_model.h").read_text()
    main = (c / "main.c").read_text()
    tols = re.search(r"dlcc_capacity\(M, out, counted, ([^,]+), ([^,]+),", main).groups()
    many = ("  {\n    dlcc_capacity_t many;\n"
            f"    if (dlcc_many(1, M, q0, t, p, waypoints, durations, &trial_load, stall, no_load, NULL, NULL, counted,"
            f" {tols[0]}, {tols[1]}, &many, NULL)) return 1;\n"
            '    printf("many_m_load_kg %.17g\\n", many.m_load);\n  }\n')
    main = main.replace('  printf("m_load_kg', many + '  printf("m_load_kg', 1)
    (c / "main.c").write_text(main)
    made = subprocess.run([build.find_compiler(), "-O1", "-Wall", "-Wextra", "-Werror", "-o", str(c / "example"),
                           str(c / "main.c"), str(c / "dlcc_model.c"), "-lm"], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    printed = subprocess.run([str(c / "example")], check=True, capture_output=True, text=True).stdout
    values = dict(line.split(" ", 1) for line in printed.splitlines())
    assert float(values["m_load_kg"]) == pytest.approx(with_rms, rel=1e-12, abs=0)
    assert float(values["many_m_load_kg"]) == pytest.approx(alone, rel=1e-12, abs=0)
