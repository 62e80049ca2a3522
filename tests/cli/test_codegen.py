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
    62.097 kg) and not (then the same limiting point as dlcc run), and no note."""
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
