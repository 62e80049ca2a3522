"""`dlcc optimize`: its report and figures (drawn while the study goes on), one clear line for a bad command
line or a singular fixed end, the README's fixed-end call, a K without optimum that does not end the study, and
`--time-law free`: the largest load at a duration with the time law optimised, on the straight-line
resolution and with a correction."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import pytest
from conftest import dlcc, write

from dlcc_sym import cli
from dlcc_sym.errors import DlccError
from optim.nlp import OptimError

EXAMPLES = Path(__file__).parents[2] / "examples"


def _tiny(label: str):  # noqa: ANN202 (a stand-in figure: the command's orchestration is tested, not the plots)
    from dlcc_sym.plots.style import new_figure

    fig = new_figure(1.0, 1.0)
    fig.add_subplot().set_title(label)
    return fig


def _tiny_compare(s):  # noqa: ANN001, ANN202 (module level: the command's workers get their jobs pickled)
    return _tiny(s.case.name)


def test_optimize_draws_the_optimised_figures_while_the_bound_is_computed(tmp_path, capsys, monkeypatch):
    """The optimised resolution's figures are started before the free-base bound: a stand-in bound that returns
    only once that figure is on disk would time out if they were drawn after the study."""
    import time

    import dlcc_sym.plots.figures as figures
    import dlcc_sym.plots.workers as workers
    import optim.report
    from dlcc_sym.cli import main

    monkeypatch.setattr(figures, "case_jobs", lambda res, folder: [
        workers.FigureJob(_tiny, (res.name,), Path(folder) / f"{res.name}_motion.png")])
    monkeypatch.setattr(optim.report, "compare_figure", _tiny_compare)
    monkeypatch.setenv(workers.WORKERS_ENV, "2")
    figure = tmp_path / "optim" / "case2_optimised_motion.png"

    def bound(robot, task, redundancy, options, warm, progress=None):  # noqa: ANN001, ANN202
        deadline = time.monotonic() + 60
        while not figure.exists():
            if time.monotonic() > deadline:
                raise TimeoutError("the optimised figures were not drawn during the bound")
            time.sleep(0.02)
        return warm

    monkeypatch.setattr(optim.report, "free_base_bound", bound)
    monkeypatch.setattr(optim.report, "start_bound", lambda *args: (math.inf, []))
    rc = main(["optimize", "--case", "case2", "-K", "2", "--grid", "12", "--quiet", "--out", str(tmp_path)])
    assert rc == 0 and figure.stat().st_size > 0 and (tmp_path / "optim" / "case2_compare.png").exists()
    assert not list((tmp_path / "optim").glob(".*.tmp"))  # each PNG written whole, then renamed


def test_optimize_command_writes_its_report(tmp_path, capsys, monkeypatch):
    """The report, and the figures started while the study goes on (`draw_later`) all written and listed."""
    import json

    import dlcc_sym.plots.figures as figures
    import dlcc_sym.plots.workers as workers
    import optim.report
    from dlcc_sym.cli import main

    monkeypatch.setattr(figures, "case_jobs", lambda res, folder: [
        workers.FigureJob(_tiny, (res.name,), Path(folder) / f"{res.name}_motion.png")])
    monkeypatch.setattr(optim.report, "compare_figure", _tiny_compare)
    monkeypatch.setenv(workers.WORKERS_ENV, "2")
    rc = main(["optimize", "--case", "case2", "-K", "2", "--no-bound", "--quiet", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0 and "case2" in out
    folder = tmp_path / "optim"
    wrote = [folder / "results.json", folder / "case2_optimised_motion.png", folder / "case2_compare.png",
             tmp_path / "optim.md"]
    assert out.splitlines()[-1] == "wrote " + ", ".join(map(str, wrote))
    assert all(p.stat().st_size > 0 for p in wrote)
    doc = json.loads((tmp_path / "optim" / "results.json").read_text())
    (case,) = doc["cases"]
    # --no-bound: neither bound is computed, and neither the table nor the JSON pretends otherwise
    lines = out.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith("case "))
    head, row = lines[i], lines[i + 2]
    assert head.split()[-2:] == ["start", "bound"] and row.split()[-2:] == ["-", "-"]
    assert case["start_bound_kg"] is None and "not computed" in case["start_bound_note"]
    assert case["free_base_bound"] is None
    best = case["optimised"][0]
    assert best["m_load_kg"] >= case["fixed_paper_grid"]["m_load_kg"] * 0.999
    assert len(best["coefficients"]) == 2 and len(best["coefficients"][0]) == 2
    assert len(best["q"]) == len(best["t"]) and "qddot" in best
    assert (tmp_path / "optim.md").read_text().startswith("# Optimising")


@pytest.mark.parametrize(("argv", "message"), [
    (["optimize", "--grid", "0"], "grid must be a whole number"),
    (["optimize", "-K", "0"], "-K 0: must be a whole number >= 1"),
    (["optimize", "--case", "case1", "-K", "4", "1000", "--no-bound"], "-K 1000: more coefficients than the "
     "optimiser's grid has intervals (78: the task's 40 points with 1 constraint point(s) inside each interval)"),
    (["optimize", "--grid", "6", "-K", "11"], "-K 11: more coefficients than the optimiser's grid has intervals (10"),
    (["optimize", "--bound", "0.5", "--box", "0.5"], "--bound: the old spelling of --box, given beside --box"),
    (["codegen", "--out", "/proc/dlcc-cannot-write-here"], "No such file or directory"),
])
def test_bad_command_lines_end_with_one_clear_line(argv, message, capsys, tmp_path):
    from dlcc_sym.cli import main

    rc = main([*argv, "--out", str(tmp_path)] if argv[0] == "optimize" else argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("dlcc: error:") and message in err and "Traceback" not in err


def test_singular_fixed_end_is_one_line_before_any_ipopt_run(monkeypatch, capsys, tmp_path):
    """Case 1 ends with the arm straight (|E − F| = l1 + l2 at t = T). With --fixed-end that pose is fixed but for
    the heading, which cannot help: the command must say so before any NLP is built, compiled or solved (it came
    after IPOPT's 120 s time limit)."""
    import optim.nlp
    import optim.report
    from dlcc_sym.cli import main

    def refuse(what: str):  # noqa: ANN202
        def call(*args, **kwargs):  # noqa: ANN202
            raise AssertionError(f"{what} before the singular end was detected")
        return call

    monkeypatch.setattr(optim.nlp, "LoadNLP", refuse("an NLP was built"))
    monkeypatch.setattr(optim.nlp, "nlp_functions", refuse("the NLP's functions were built"))
    monkeypatch.setattr(optim.report, "compile_ahead", refuse("the NLPs were queued to compile"))
    monkeypatch.setattr(optim.report, "start_bound", refuse("the start bound ran"))
    rc = main(["optimize", str(EXAMPLES / "paper_case1.toml"), "-K", "4", "--fixed-end", "--no-plots", "--out",
               str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert err[-1].startswith("dlcc: error: --fixed-end:") and "heading" in err[-1] and "straight" in err[-1]
    assert "Traceback" not in "\n".join(err) and "AssertionError" not in "\n".join(err)


def test_the_readmes_fixed_end_call_works_on_a_shipped_example(capsys, tmp_path):
    """README: `dlcc optimize examples/three_link.toml -K 6 --fixed-end` (here on 6 grid points to stay fast). The
    path's quintic law starts without acceleration, so t = 0 bounds nothing: the start bound is inf, not the LP's
    1e6 cap printed as a number."""
    import json

    from dlcc_sym.cli import main

    rc = main(["optimize", str(EXAMPLES / "three_link.toml"), "-K", "6", "--fixed-end", "--grid", "6", "--no-plots",
               "--quiet", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0
    (case,) = json.loads((tmp_path / "optim" / "results.json").read_text())["cases"]
    (best,) = case["optimised"]
    assert best["status"] == "ok" and best["coefficients_per_variable"] == 6
    assert best["m_load_kg"] > case["fixed_paper_grid"]["m_load_kg"]
    assert case["free_base_bound"]["m_load_kg"] >= best["m_load_kg"] * (1 - 1e-9)
    x_f, y_f, *angles = best["q"][-1]  # fixed end: the end task vector did not move (last waypoint of the TOML)
    assert best["t"][-1] == pytest.approx(2.5) and (x_f, y_f) == pytest.approx((0.6, 0.3), abs=1e-6)
    assert sum(angles) == pytest.approx(math.radians(45), abs=1e-6)
    assert case["start_bound_kg"] == "inf" and out.splitlines()[2].split()[-1] == "inf"


def test_a_family_member_without_optimum_does_not_end_the_study(tmp_path, capsys, monkeypatch):
    """One K for which IPOPT finds nothing (seen with --free-start: K = 8 gave up after K = 4 had found 229 kg)
    is reported in the table's files and the study goes on; only when no K finds one does the command fail, with
    the first K's reason."""
    import json

    import optim.report
    from dlcc_sym.cli import main

    real = optim.report.optimize

    def second_k_fails(robot, task, redundancy, options, settings, **kw):
        if settings.coefficients == 3:
            raise OptimError("IPOPT found no resolution in this family (test)")
        return real(robot, task, redundancy, options, settings, **kw)

    monkeypatch.setattr(optim.report, "optimize", second_k_fails)
    argv = ["optimize", "--case", "case2", "--grid", "12", "--no-bound", "--no-plots", "--quiet", "--out"]
    assert main([*argv, str(tmp_path), "-K", "3", "2", "--search", "2"]) == 0  # the search takes the failed K
    (case,) = json.loads((tmp_path / "optim" / "results.json").read_text())["cases"]
    assert [r["coefficients_per_variable"] for r in case["optimised"]] == [2]
    assert case["failed"] == [{"coefficients_per_variable": 3, "error": "IPOPT found no resolution in this family "
                                                                         "(test)"}]
    md = (tmp_path / "optim.md").read_text()
    assert "| optimised, K = 3 | no optimum: IPOPT found no resolution" in md
    assert "search over the same K = 3 coefficients" in md and "against IPOPT's no optimum at this K." in md
    capsys.readouterr()
    assert main([*argv, str(tmp_path / "none"), "-K", "3"]) == 2
    assert "dlcc: error: IPOPT found no resolution in this family (test)" in capsys.readouterr().err


def test_optimize_case_with_a_config_is_an_error(tmp_path, capsys):
    rc, _, err = dlcc("optimize", EXAMPLES / "three_link.toml", "--case", "case1", "--out", tmp_path, capsys=capsys)
    assert rc == 2 and err.startswith("dlcc: error: --case:")


@pytest.mark.parametrize("quiet", [False, True])
def test_optimize_quiet_silences_the_note(quiet, tmp_path, capsys, monkeypatch):
    import optim.report

    def stop(*args, **kwargs):
        raise DlccError("stopped before solving")

    monkeypatch.setattr(optim.report, "study", stop)
    # three_link.toml counts the arm only; the optimiser counts arm+wheels and says so unless --quiet
    argv = ["optimize", EXAMPLES / "three_link.toml", "--out", tmp_path] + (["--quiet"] if quiet else [])
    rc, _, err = dlcc(*argv, capsys=capsys)
    assert rc == 2 and "stopped before solving" in err
    assert ("note:" in err) is not quiet


def test_optimize_box_is_its_own_option_and_the_old_spelling_still_works(capsys):
    """--bound (the coefficients' box) read as the pair of --no-bound (skip the two upper bounds): it is --box now;
    --bound still sets the box, with a note."""
    from dlcc_sym.cli.optimize import _box

    parser = cli.build_parser()
    assert _box(parser.parse_args(["optimize", "--box", "0.7"])) == 0.7
    assert capsys.readouterr().err == ""
    assert _box(parser.parse_args(["optimize", "--bound", "0.6"])) == 0.6
    assert "--bound (the coefficients' box) is now --box" in capsys.readouterr().err
    assert _box(parser.parse_args(["optimize"])) == 1.0
    helptext = parser._subparsers._group_actions[0].choices["optimize"].format_help()
    assert "--box M" in helptext and "--bound" not in helptext.replace("--no-bound", "")


def test_a_singular_fixed_end_is_reported_once_and_before_any_nlp_is_compiled(monkeypatch, capsys, tmp_path):
    """The --fixed-end error came twice (first as "going on with the other K" with no other K) and, with an empty
    cache, after the NLPs' compile (42 s): the end pose is checked first now."""
    import optim.report

    def no_compile(*args, **kwargs):
        raise AssertionError("the NLPs were compiled before the end pose was checked")

    monkeypatch.setattr(optim.report, "compile_ahead", no_compile)
    rc, out, err = dlcc("optimize", EXAMPLES / "paper_case1.toml", "-K", "4", "--fixed-end", "--no-plots", "--out",
                        tmp_path, capsys=capsys)
    assert rc == 2 and err.count("makes J_a singular at t = T") == 1, err
    assert err.strip().splitlines()[-1].startswith("dlcc: error: --fixed-end:")


ROOT = Path(__file__).resolve().parents[2]
CASE2 = (ROOT / "examples" / "paper_case2.toml").read_text().replace("grid = 40", "grid = 8")


@pytest.fixture(autouse=True)
def _vm(monkeypatch):
    monkeypatch.setenv("DLCC_BACKEND", "vm")  # a new spline structure: the VM, not a compile per test


def test_the_free_law_carries_more_than_the_cubic_and_its_law_runs(tmp_path, capsys):
    path = write(tmp_path, CASE2)
    rc, out, err = dlcc("optimize", path, "--time-law", "free", "--law-coefficients", "8", "-K", "2",
                        "--duration", "1.5", "--counted", "arm", "--quiet", "--out", tmp_path / "o",
                        capsys=capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "o" / "free_law.json").read_text())
    assert doc["duration_s"] == 1.5 and [m["coefficients"] for m in doc["members"]] == [0, 2]
    straight = doc["members"][0]
    # the cubic at 1.5 s on the task's grid; the free law on the optimiser's 10x grid, t = T included
    assert straight["m_load_10x_kg"] > 1.2 * doc["fixed_m_load_kg"]
    assert straight["m_load_10x_kg"] >= straight["m_load_nlp_kg"] * (1 - 1e-3)
    lines = tomllib.loads((tmp_path / "o" / "case2_law.toml").read_text())["trajectory"]
    best = max(doc["members"], key=lambda m: min(m["m_load_kg"], m["m_load_10x_kg"]))
    assert lines["law"] == best["law"] and lines["duration"] == 1.5


def test_duration_without_the_free_law_is_one_line(tmp_path, capsys):
    rc, _, err = dlcc("optimize", write(tmp_path, CASE2), "--duration", "1.5", "--out", tmp_path / "o",
                      capsys=capsys)
    assert rc == 2 and "--duration: with --time-law free" in err and len(err.strip().splitlines()) == 1


def test_a_singular_end_on_too_few_points_is_one_line(tmp_path, capsys):
    """Paper Case 1 ends stretched (singular): the free law extrapolates the rates at t = T from the last four
    points, and a grid of 2 with 4 law coefficients gives it 3 (before: a numpy traceback, the end rows reading
    points of negative index)."""
    text = (EXAMPLES / "paper_case1.toml").read_text().replace("grid = 40", "grid = 2")
    rc, _, err = dlcc("optimize", write(tmp_path, text), "--time-law", "free", "--law-coefficients", "4", "--quiet",
                      "--out", tmp_path / "o", capsys=capsys)
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "trajectory.grid" in err and "--law-coefficients" in err
    assert not (tmp_path / "o").exists()


def test_the_free_law_takes_between(tmp_path, capsys, monkeypatch):
    """--between reaches the free law's settings (it sets the optimiser's points and the refinement's start)."""
    import optim.free_law

    seen = []

    def stand_in(robot, task, redundancy, options, settings, duration, **kw):  # noqa: ANN001, ANN202
        seen.append(settings.between)
        raise OptimError("no optimum (a stand-in)")

    monkeypatch.setattr(optim.free_law, "max_load", stand_in)
    rc, _, err = dlcc("optimize", write(tmp_path, CASE2), "--time-law", "free", "--between", "0", "-K", "2",
                      "--counted", "arm", "--quiet", "--out", tmp_path / "o", capsys=capsys)
    assert rc == 2 and "a stand-in" in err
    assert seen == [0, 0]


def test_the_free_law_solves_the_straight_line_once_for_k_0(tmp_path, capsys, monkeypatch):
    """-K 0 is the straight-line resolution, which the free law solves anyway: one run, one row, not two."""
    import optim.free_law

    seen = []

    def stand_in(robot, task, redundancy, options, settings, duration, **kw):  # noqa: ANN001, ANN202
        seen.append(settings)
        raise OptimError("no optimum (a stand-in)")

    monkeypatch.setattr(optim.free_law, "max_load", stand_in)
    rc, _, err = dlcc("optimize", write(tmp_path, CASE2), "--time-law", "free", "-K", "0", "--counted", "arm",
                      "--quiet", "--out", tmp_path / "o", capsys=capsys)
    assert rc == 2 and "a stand-in" in err
    assert len(seen) == 1
