"""A user's run never writes the checkout's committed reports/; `dlcc reports` alone regenerates them, all of them."""

from __future__ import annotations

import fnmatch
import shutil
import subprocess
from pathlib import Path

import pytest
from conftest import dlcc

ROOT = Path(__file__).resolve().parents[2]


def _git(*args: str) -> subprocess.CompletedProcess:
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


def test_dlcc_paper_writes_into_an_untracked_folder_by_default(tmp_path, capsys, monkeypatch):
    """Following the README (`dlcc paper` in the checkout) rewrote the 16 tracked PNGs of reports/paper/."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = dlcc("paper", "--no-plots", capsys=capsys)
    assert rc == 0, err
    assert (tmp_path / "dlcc_out" / "paper" / "results.json").exists() and not (tmp_path / "reports").exists()
    assert out.rstrip().endswith(f"wrote {Path('dlcc_out') / 'paper' / 'results.json'}")


@pytest.mark.parametrize("argv", [["optimize"], ["robots", "x.toml"], ["bench"]], ids=lambda a: a[0])
def test_the_other_commands_default_to_the_same_untracked_folder(argv):
    """`dlcc optimize` rewrote reports/optim.md without its committed tip-over section, `dlcc bench` reports/bench.*
    (and `dlcc sweep --bench` reports/study_bench.json: benchmarks.sweep.main)."""
    from dlcc_sym import cli

    args = cli.build_parser().parse_args(argv)
    assert (args.out or "dlcc_out") == "dlcc_out"
    source = "".join((ROOT / p).read_text() for p in ("dlcc_sym/cli/optimize.py", "dlcc_sym/cli/codegen.py",
                                                      "benchmarks/sweep.py"))
    assert '"reports"' not in source


def test_what_the_commands_write_by_default_is_ignored_by_git():
    """After the README's commands, 9 folders (examples/*_out/, examples/tiago_optim/, ...) were untracked and not
    ignored."""
    paths = ["dlcc_out/paper/results.json", "examples/three_link_out/results.json", "examples/tiago_optim/optim.md",
             "examples/footprint_sweep/results.csv", "examples/tiago_fastest/fastest.json",
             "examples/paper_case1_solve/solve.json", "examples/tiago_map/tiago_map.csv",
             "dlcc_out/paper_map/case1_tipover_map.csv"]
    ignored = _git("check-ignore", *paths).stdout.split()
    assert ignored == paths


def test_dlcc_reports_regenerates_every_tracked_report():
    """Each committed file of reports/ is written by one of `dlcc reports`' commands, and each command's files are
    tracked: together they are the tracked reports exactly."""
    from dlcc_sym.cli.reports import REPORTS

    tracked = [p.removeprefix("reports/") for p in _git("ls-files", "reports").stdout.split()]
    assert tracked
    for path in tracked:
        owners = [n for n, r in REPORTS.items() if any(fnmatch.fnmatch(path, g) for g in r.writes)]
        assert len(owners) == 1, (path, owners)
    for name, r in REPORTS.items():
        for glob in r.writes:
            assert fnmatch.filter(tracked, glob), (name, glob)


def test_dlcc_reports_runs_each_command_into_the_checkouts_reports(capsys, monkeypatch):
    """The commands as they are run: the optimiser's report with its tip-over and free-start section (--stability
    8, the section README cites), the configs by their checkout paths."""
    from dlcc_sym import cli

    rc, _, err = dlcc("reports", "optimise", capsys=capsys)
    assert rc == 2 and err == "dlcc: error: reports: no report 'optimise'; the reports: paper, optim, robots, bench, " \
                              "cold, study-bench, pareto\n"
    ran: list[list[str]] = []
    from dlcc_sym.cli.reports import run

    args = cli.build_parser().parse_args(["reports", "optim", "robots"])
    assert run(args, lambda argv: ran.append(list(argv)) or 0) == 0
    out = str(ROOT / "reports")
    assert ran == [["optimize", "--stability", "8", "--out", out],
                   ["robots", str(ROOT / "examples" / "tiago.toml"), str(ROOT / "examples" / "panda_on_base.toml"),
                    "--out", out]]
