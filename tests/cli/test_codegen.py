"""`dlcc codegen`: a config and --case together are one clear error."""

from __future__ import annotations

from pathlib import Path

from conftest import dlcc

ROOT = Path(__file__).resolve().parents[2]

EXAMPLES = ROOT / "examples"


def test_codegen_case_with_a_config_is_an_error(tmp_path, capsys):
    out = tmp_path / "c"
    rc, _, err = dlcc("codegen", "--out", out, "--case", "case2", EXAMPLES / "three_link.toml", capsys=capsys)
    assert rc == 2
    assert err.startswith("dlcc: error: --case:") and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_codegen_says_its_reduction_leaves_out_the_continuous_torque(tmp_path, capsys):
    """The exported library's own reduction is per point: a config with a continuous torque is told so in one
    note, and the export is written."""
    from conftest import write

    text = (EXAMPLES / "paper_case1.toml").read_text().replace(
        "arm = { stall_torque = 63.22, no_load_speed = 3.5 }",
        "arm = { stall_torque = 63.22, no_load_speed = 3.5, continuous_torque = 20.0 }")
    out = tmp_path / "c"
    rc, _, err = dlcc("codegen", write(tmp_path, text), "--out", out, capsys=capsys)
    assert rc == 0 and (out / "dlcc_model.h").exists()
    assert err.startswith("note: the exported library's dlcc_reduce does not count motors.*.continuous_torque")
