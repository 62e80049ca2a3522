"""The outer NLP: a 1-D problem solved independently, never worse than its start, clear failures."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import three_link_case

from dlcc_sym import Options, ParameterError, Task, evaluate
from dlcc_sym.model.correction import PathCorrection, refit
from optim.nlp import OptimError, OptimSettings, optimize

WHEELS = Options(counted="arm+wheels")
EXAMPLES = Path(__file__).parents[2] / "examples"


def test_correction_keeps_start_and_rests_at_both_ends():
    tau = ca.SX.sym("tau")
    for corr in (PathCorrection(5, True), PathCorrection(5, False), PathCorrection(1, True),
                 PathCorrection(5, True, True), PathCorrection(3, False, True), PathCorrection(1, True, True)):
        shape = corr.functions(tau)
        assert shape.numel() == corr.count
        f = ca.Function("f", [tau], [shape, ca.jacobian(shape, tau)])
        v0, d0 = (np.asarray(x).ravel() for x in f(0.0))
        v1, d1 = (np.asarray(x).ravel() for x in f(1.0))
        assert np.allclose(d0, 0) and np.allclose(d1, 0)  # at rest at both ends
        # a free start moves only through the first coefficient (its shape is 1 at t = 0), a kept one not at all
        np.testing.assert_allclose(v0, np.eye(corr.count)[0] if corr.free_start else 0, atol=1e-15)
        assert np.allclose(v1, 0) != corr.free_end  # a free end moves, a fixed one does not


def test_a_kept_start_is_a_member_of_the_free_start_family(cases):
    """A free start adds one shape (the start offset) in front of the kept start's: with offset 0 both corrections
    are the same path, so the kept family is a member of the free one (what the optimiser's comparison relies on)."""
    c = cases["case2"]
    coef = 0.05 * np.random.default_rng(3).standard_normal((2, 4))
    kept = dataclasses.replace(c.task, correction=PathCorrection(4), coefficients=tuple(map(tuple, coef)))
    free = dataclasses.replace(c.task, correction=PathCorrection(4, True, True),
                               coefficients=tuple(map(tuple, np.hstack([np.zeros((2, 1)), coef]))))
    a, b = evaluate(c.robot, kept, c.redundancy), evaluate(c.robot, free, c.redundancy)
    assert b.m_load == pytest.approx(a.m_load, rel=1e-12)
    np.testing.assert_allclose(b.motion.q, a.motion.q, atol=1e-12)


def test_single_coefficient_equals_moving_the_end_value(cases):
    """With K = 1 and a free end the correction is c·(3τ² − 2τ³): on a one-segment cubic path that is the straight
    line to an end value moved by c. Two code paths (correction input vs. moved waypoint) must agree."""
    c = cases["case2"]
    shifted = [list(w) for w in c.task.waypoints]
    shifted[1][3] += 0.2
    a = evaluate(c.robot, dataclasses.replace(c.task, waypoints=shifted), c.redundancy)
    b = evaluate(c.robot, dataclasses.replace(c.task, correction=PathCorrection(1), coefficients=((0.0,), (0.2,))),
                 c.redundancy)
    assert b.m_load == pytest.approx(a.m_load, rel=1e-12)
    assert np.allclose(a.motion.q, b.motion.q, atol=1e-12)


def test_one_dimensional_optimum_matches_a_direct_search(cases):
    """Only the elbow's end value may move (K = 1, vary beta): the NLP's optimum must be the maximum of m_load over
    that end value, found here by a scan and golden-section search with the ordinary evaluator on straight lines."""
    c = cases["case2"]
    settings = OptimSettings(coefficients=1, vary=("beta",), speed_margin=0.0, det_margin=1e-4, between=0,
                             max_drop=1.0, bound=0.6)
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, settings)
    grid = dataclasses.replace(c.task, grid=c.task.grid, include_end=True)

    def load(shift: float) -> float:
        w = [list(v) for v in grid.waypoints]
        w[1][3] += shift
        r = evaluate(c.robot, dataclasses.replace(grid, waypoints=w), c.redundancy, WHEELS)
        return r.m_load if r.capacity.c_min == 0 else 0.0

    shifts = np.linspace(-0.6, 0.6, 61)
    values = [load(s) for s in shifts]
    i = int(np.argmax(values))
    lo, hi = shifts[max(i - 1, 0)], shifts[min(i + 1, len(shifts) - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        a, b = hi - g * (hi - lo), lo + g * (hi - lo)
        if load(a) > load(b):
            hi = b
        else:
            lo = a
    best = load((lo + hi) / 2)
    assert res.m_load == pytest.approx(best, rel=1e-5)
    assert res.coefficients[0, 0] == 0.0  # alpha was not allowed to move
    assert res.coefficients[1, 0] == pytest.approx((lo + hi) / 2, abs=2e-3)


def test_never_below_the_fixed_resolution_and_checked_independently(cases):
    c = cases["case2"]
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=4))
    assert res.m_load >= res.fixed.m_load
    assert res.m_load > 1.05 * res.fixed.m_load  # the family does improve on the straight line here
    assert res.agreement <= 1e-6 * res.m_load
    assert res.fine_drop <= 0.01
    assert res.optimised.capacity.status == "ok"


def test_too_fast_is_a_clear_error(cases):
    c = cases["case2"]
    with pytest.raises(OptimError, match="no resolution in this family"):
        optimize(c.robot, dataclasses.replace(c.task, durations=(0.25,)), c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, between=0, max_iter=150))


def test_unreachable_fixed_end_is_a_clear_error(cases):
    """F must end 1.5 m from the tip, the arm reaches 1 m, and the end value may not move."""
    c = cases["case1"]
    task = dataclasses.replace(c.task, waypoints=(c.task.waypoints[0], (1.5, 0.75, 0.0, 0.75)))
    with pytest.raises(OptimError, match="no resolution in this family"):
        # 15 iterations are enough to give up: past them IPOPT's iterates diverge (dual infeasibility ~1e13) and
        # each iteration refactorises many times, seconds to minutes depending on rounding
        optimize(c.robot, task, c.redundancy, WHEELS,
                 OptimSettings(coefficients=2, free_end=False, between=0, max_iter=15))


def test_unknown_varied_variable(cases):
    c = cases["case2"]
    with pytest.raises(ParameterError, match="vary"):
        optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=1, vary=("x_f",)))


def test_a_spline_time_law_is_refused_by_name(cases):
    """The resolution optimiser's NLP reads a named law's reference; a spline law's coefficients are no input of
    it: one line naming the key, before anything is built."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, time_law="spline", law=(0.0, 0.0, 0.5, 1.0, 1.0))
    with pytest.raises(ParameterError, match=r"^trajectory.time_law: the resolution optimiser takes a named"):
        optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=2))


def test_refit_reproduces_a_coarse_correction():
    coarse, fine = PathCorrection(3), PathCorrection(20)
    c = np.array([[0.1, -0.2, 0.3], [0.0, 0.05, -0.1]])
    c_fine = refit(coarse, c, fine)
    tau = ca.SX.sym("tau")
    f_c = ca.Function("c", [tau], [ca.mtimes(ca.DM(c), coarse.functions(tau))])
    f_f = ca.Function("f", [tau], [ca.mtimes(ca.DM(c_fine), fine.functions(tau))])
    for t in np.linspace(0, 1, 23):
        assert np.allclose(np.asarray(f_c(t)), np.asarray(f_f(t)), atol=1e-3)


def test_task_rejects_bad_coefficients(cases):
    with pytest.raises(ParameterError, match="coefficients"):
        Task(waypoints=cases["case2"].task.waypoints, durations=(2.0,), correction=PathCorrection(2),
             coefficients=((0.0,), (0.0,)))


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


def test_start_bound_caps_every_resolution(cases):
    """At t = 0 the robot rests in the kept start pose: a linear programme in the redundancy accelerations bounds
    every resolution's load. Case 1's optimum is limited exactly there (joint 1 and both wheels), Case 2's later."""
    from optim.bound import start_bound

    c1 = cases["case1"]
    bound1, active = start_bound(c1.robot, c1.task, c1.redundancy, WHEELS)
    best1 = optimize(c1.robot, c1.task, c1.redundancy, WHEELS, OptimSettings(coefficients=12))
    assert best1.m_load == pytest.approx(bound1, rel=1e-6)
    assert set(active) == {"joint1", "wheel_right", "wheel_left"}
    c2 = cases["case2"]
    bound2, _ = start_bound(c2.robot, c2.task, c2.redundancy, WHEELS)
    best2 = optimize(c2.robot, c2.task, c2.redundancy, WHEELS, OptimSettings(coefficients=4))
    assert best2.m_load < bound2
    # and the straight line's own first point never beats the bound
    for c, b in ((c1, bound1), (c2, bound2)):
        first = evaluate(c.robot, dataclasses.replace(c.task, grid=1), c.redundancy, WHEELS)
        assert first.m_load <= b * (1 + 1e-9)


def test_warm_start_solves_the_nlp_equations(cases):
    """The warm start (explicit RK4 by `Model.step`, its linear solves by QR) must satisfy the NLP's own equations
    (RK4 inside each interval block with the stage derivatives solved by `nlp_blocks.small_solve`): the state and
    rate variables are those of one discretisation."""
    from optim.nlp import LoadNLP

    c = cases["case2"]
    nlp = LoadNLP(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=3))
    g = nlp.solver.get_function("nlp_g")
    c0 = 0.05 * np.random.default_rng(1).standard_normal((nlp.r, nlp.k))
    values = np.asarray(g(nlp.initial_guess(c0, 1.0), nlp.p)).ravel()
    equal = (nlp.lbg == 0) & (nlp.ubg == 0)
    assert equal.sum() > 1000
    assert np.abs(values[equal]).max() < 1e-12


def test_tipover_rows_reach_the_nlp_and_the_start_bound(cases):
    """The NLP and the start bound read the tip-over limit's rows from the same objects as the evaluator: with
    tip-over counted the NLP's optimum is what the ordinary evaluator gives on its grid, never above the start bound
    with tip-over, which itself is at most the bound without it (one more limit can only lower it)."""
    from dlcc_sym.io.presets import PAPER_SUPPORT
    from optim.bound import start_bound

    c = cases["case1"]
    robot = dataclasses.replace(c.robot, support=PAPER_SUPPORT)
    task = dataclasses.replace(c.task, grid=15)
    tip = Options(counted="arm+wheels+tipover")
    bound_tip, active = start_bound(robot, task, c.redundancy, tip)
    bound, _ = start_bound(robot, task, c.redundancy, WHEELS)
    assert bound_tip < bound * (1 - 1e-3)
    assert any(a.startswith("tipover") for a in active)
    best = optimize(robot, task, c.redundancy, tip, OptimSettings(coefficients=4))
    assert best.optimised.options.counted == "arm+wheels+tipover"
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load > best.fixed.m_load
    assert best.m_load <= bound_tip * (1 + 1e-6)
    # the evaluator confirms that the tip-over limit is respected along the optimised path
    tipover = best.optimised.capacity.allowable_of("tipover")
    assert np.all(tipover >= best.m_load * (1 - 1e-9))


def test_traction_rows_reach_the_nlp_and_the_start_bound(cases, monkeypatch):
    """The NLP and the start bound read the traction limit's rows (the compliant support's certain loads, not affine
    in the load) from the same objects as the evaluator: with traction counted the NLP's optimum is what the
    evaluator gives on its grid, the traction columns at their limit there, never above the start bound with
    traction, which is below the bound without it. With the casters lumped the NLP quoted 39.857 kg here, where the
    compliant support allows 36.05 kg."""
    from dlcc_sym.io.presets import PAPER_SUPPORT
    from dlcc_sym.reference.support_statics import grips, point_lines
    from optim.bound import start_bound

    monkeypatch.setenv("DLCC_BACKEND", "vm")  # no compile for this support
    c = cases["case1"]
    robot = dataclasses.replace(c.robot, support=dataclasses.replace(PAPER_SUPPORT, mu=1.0))
    task = dataclasses.replace(c.task, grid=15)
    traction = Options(counted="arm+wheels+traction")
    bound_traction, active = start_bound(robot, task, c.redundancy, traction)
    bound, _ = start_bound(robot, task, c.redundancy, WHEELS)
    assert bound_traction < bound * (1 - 1e-3)
    assert any(a.startswith("traction") for a in active)
    best = optimize(robot, task, c.redundancy, traction, OptimSettings(coefficients=4))
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load > best.fixed.m_load
    assert best.m_load <= bound_traction * (1 + 1e-6)
    assert best.optimised.capacity.limiting.limit == "traction"
    allowed = best.optimised.capacity.allowable_of("traction")
    assert np.all(allowed >= best.m_load * (1 - 1e-9))
    # the optimised path's load grips at every point by the reference's compliant support (scipy, load by load)
    res, sup = best.optimised, robot.support
    pts = np.asarray(sup.points)[sup.contact_order(robot.base.half_track)]
    for line in point_lines(res):
        assert all(grips(pts, np.ones(len(pts)), 1.0, 0, 1, line, best.m_load * (1 - 1e-9)).values())


# ---------------------------------------------------------------------------------------------------- fixed end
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


def test_fixed_end_singularity_is_judged_over_the_free_heading(cases):
    """What a fixed end leaves free is the heading. Where the family's task vector does not see the base turn
    about F (base_position, elbow_and_tool_angle), J_a's ratio is the same at every heading of the end pose (the
    proof in optim.end_pose): Case 1's straight arm is singular whatever the heading, and is reported. Where the
    task vector does see it (θ1 measured from the base), the ratio moves with the heading: a straight line that
    ends singular is then not reported as hopeless."""
    from dlcc_sym import BasePosition, JointAngles, Redundancy
    from dlcc_sym.chain.structure import get_model, structure_of
    from optim.end_pose import singular_end, turn_direction, turn_invariant

    for name in ("case1", "case2"):
        c = cases[name]
        task = dataclasses.replace(c.task, include_end=True)
        model = get_model(structure_of(c.robot, task, c.redundancy))
        p = c.robot.parameter_vector()
        end = evaluate(c.robot, task, c.redundancy).motion.q[-1]
        x_end = np.asarray(task.waypoints[-1])
        assert turn_invariant(model, p)
        base = model.kinematics(end, p)
        for s in np.linspace(-math.pi, math.pi, 13):  # the base turned about F, the arm held in place
            turned = model.kinematics(end + s * turn_direction(model.nq), p)
            assert np.allclose(np.asarray(turned[0]), np.asarray(base[0]), atol=1e-12)  # the same end task vector
            assert float(turned[7]) == pytest.approx(float(base[7]), rel=1e-9, abs=1e-15)  # the same J_a ratio
        why = singular_end(model, p, x_end, end, 0.02)
        assert (why is not None) == (name == "case1")

    # 3 links, F and θ1 prescribed; at the end link 1 points away from the tip and links 2–3 come back straight
    # (θ2 = π, θ3 = 0): at that heading the tip is at the full reach of links 2–3 from joint 2, at others it is not
    robot, _, _ = three_link_case()
    red = Redundancy(BasePosition(), JointAngles((1,)))
    probe = Task(waypoints=((0.0,) * 5, (1.0,) * 5), durations=(2.0,))
    model = get_model(structure_of(robot, probe, red))
    p = robot.parameter_vector()
    end = np.array([0.0, 0.0, 0.0, 0.0, math.pi, 0.0])
    x_end = np.asarray(model.kinematics(end, p)[0]).ravel()
    assert not turn_invariant(model, p)
    assert float(model.kinematics(end, p)[7]) < 1e-6
    notes = []
    assert singular_end(model, p, x_end, end, 0.02, notes.append) is None
    assert len(notes) == 1 and "turn the base" in notes[0]


def test_an_unconverged_run_is_not_reported_as_checked(cases):
    """IPOPT stopped early: its last iterate violates the NLP's constraints, so its load is no result and the
    evaluator was never asked. The progress line used to print "m_load 1.6108 kg (evaluator 0.0000 kg)", as if
    the two disagreed."""
    c = cases["case2"]
    lines: list[str] = []
    res = optimize(c.robot, c.task, c.redundancy, WHEELS, OptimSettings(coefficients=2, between=0, max_iter=2,
                                                                        max_drop=1.0), progress=lines.append)
    (run,) = [line for line in lines if line.startswith("start 1/1")]
    assert "Maximum_Iterations_Exceeded" in run
    assert "evaluator" not in run and "not converged" in run and "not evaluated" in run
    violation = float(re.search(r"violates the constraints by ([\d.e+-]+)", run).group(1))
    assert violation > 1e-10  # the NLP's own constraint tolerance: this iterate is not feasible
    assert res.m_load == res.fixed.m_load  # and the straight line is kept


def test_an_optimum_on_the_no_load_limit_stays_realizable_without_load(cases):
    """The NLP promises every load in [0, m] (the band with the load and without it). Where the optimum rests on
    the no-load limit, IPOPT's tolerance (~1e-10) used to leave the no-load torque just outside the band: the
    evaluator then wanted a minimum load of 6e-9 kg (Case 2, K = 5 on 6 points), and on
    examples/three_link.toml's free-base bound it rejected the optimum outright (m_load 0)."""
    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=6)
    res = optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=5, between=0, max_drop=1.0))
    tau = res.optimised.torques
    ts = c.robot.motor_vectors()[0]
    gap = np.min(np.minimum(tau.upper - tau.tau_nl, tau.tau_nl - tau.lower) / ts)
    assert res.m_load > 1.2 * res.fixed.m_load  # the optimum does use the freedom
    assert gap >= 0  # the robot alone follows the path: no load is needed
    assert res.optimised.capacity.c_min == 0 and res.optimised.capacity.status == "ok"
    assert res.agreement <= 1e-6 * res.m_load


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


def test_compare_figure_labels_each_curve_with_its_own_result(cases, monkeypatch):
    """reports/optim/case2_compare.png called the free-base bound "optimised" (44.61 kg, while the table's optimised
    is the best family member, 44.367 kg) and cut the load curves at 4x m_load without saying so. Built here from
    three evaluated resolutions with different loads (no IPOPT): each curve must carry its own result's data and
    label, and the figure must state the cut."""
    from optim.nlp import OptimResult, optimiser_task
    from optim.report import CaseStudy, compare_figure

    monkeypatch.setenv("DLCC_BACKEND", "vm")
    c = cases["case2"]
    grid = optimiser_task(dataclasses.replace(c.task, grid=8), OptimSettings(coefficients=1))

    def member(k: int, shift: float) -> OptimResult:
        settings = OptimSettings(coefficients=k)
        coef = np.zeros((2, k))
        coef[1, :] = shift

        def on_grid(cf: np.ndarray):
            task = dataclasses.replace(grid, correction=PathCorrection(k), coefficients=tuple(map(tuple, cf)))
            return evaluate(c.robot, task, c.redundancy, WHEELS)

        run, fixed = on_grid(coef), on_grid(np.zeros((2, k)))
        return OptimResult(settings, coef, run.m_load, fixed, run, run, [0.0], ["Solve_Succeeded"], [0])

    family, bound = member(1, 0.1), member(3, 0.2)
    assert len({family.fixed.m_load, family.m_load, bound.m_load}) == 3
    study = CaseStudy(c, WHEELS, family.fixed, families=[family], bound=bound)
    ax = compare_figure(study).axes[1]
    curves = {line.get_label().split(":")[0]: line for line in ax.get_lines() if "m_load" in line.get_label()}
    assert set(curves) == {"straight line", "optimised, K = 1", "free base, K = 3"}
    top = ax.get_ylim()[1]
    for key, res in (("straight line", family.fixed), ("optimised, K = 1", family.optimised),
                     ("free base, K = 3", bound.optimised)):
        assert f"{res.m_load:.3f} kg" in curves[key].get_label()
        shown, true = np.asarray(curves[key].get_ydata()), res.capacity.allowable_min
        below = true < top
        assert np.allclose(shown[below], true[below]) and np.all(shown[~below] >= top)  # cut only above the top
    assert top == pytest.approx(4 * max(family.m_load, bound.m_load, family.fixed.m_load))
    assert any(f"cut at {top:.4g} kg" in text.get_text() for text in ax.texts)


def test_free_start_moves_the_start_pose_only_through_its_offset(cases):
    """With a free start the NLP's start pose is a variable: the optimum is checked by the ordinary evaluator,
    which solves the start configuration for the shifted start task vector; the end effector's start and the rest
    start are kept, and the kept straight line is a feasible member (so the optimum is never below it)."""
    from dlcc_sym.chain.structure import get_model, structure_of

    c = cases["case2"]
    task = dataclasses.replace(c.task, grid=15)
    best = optimize(c.robot, task, c.redundancy, WHEELS, OptimSettings(coefficients=2, free_start=True))
    res = best.optimised
    assert best.coefficients.shape == (2, 3)  # the start offset in front of K = 2
    assert best.agreement < 1e-6 * best.m_load
    assert best.m_load >= best.fixed.m_load
    model = get_model(structure_of(c.robot, res.task, c.redundancy))
    start = np.asarray(model.kinematics(q=res.motion.q[0], p=c.robot.parameter_vector())["task"]).ravel()
    np.testing.assert_allclose(start[:2], task.waypoints[0][:2], atol=1e-10)
    np.testing.assert_allclose(start[2:], np.asarray(task.waypoints[0][2:]) + best.coefficients[:, 0], atol=1e-10)
    assert np.abs(res.motion.qdot[0]).max() < 1e-12


def test_a_family_member_without_optimum_does_not_end_the_study(tmp_path, capsys, monkeypatch):
    """One K for which IPOPT finds nothing (seen with --free-start: K = 8 gave up after K = 4 had found 229 kg)
    is reported in the table's files and the study goes on; only when no K finds one does the command fail, with
    the first K's reason."""
    import json

    import optim.report
    from dlcc_sym.cli import main
    from optim.nlp import OptimError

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
