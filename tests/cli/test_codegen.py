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
