"""The compiled path: agreement with CasADi's VM and the numpy pipeline, the disk cache, the exported C example."""

from __future__ import annotations

import dataclasses
import logging
import math
import shutil
import subprocess

import numpy as np
import pytest
from conftest import elbow_tool_case_n3, random_robot, three_link_case

from dlcc_sym import BasePosition, Redundancy, Task
from dlcc_sym.chain.model import Structure
from dlcc_sym.chain.structure import get_model, structure_of
from dlcc_sym.cli import main as cli_main
from dlcc_sym.compiled import build, csource, runtime
from dlcc_sym.compiled.backend import trajectory_function
from dlcc_sym.compiled.kernels import Kernels, block_solve
from dlcc_sym.errors import CodegenError
from dlcc_sym.limits.limits import ON_JUMP
from dlcc_sym.model.support import SupportLayout
from dlcc_sym.pipeline.evaluate import assemble, evaluate
from dlcc_sym.pipeline.start_pose import start_configuration
from dlcc_sym.reference import numpy_pipeline

HAVE_CC = build.find_compiler() is not None
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")
MOTION = ("q", "qdot", "qddot", "det", "det_ratio", "tau_nl", "tau_l", "lateral_nl", "lateral_l", "speeds", "tip")


@pytest.fixture(autouse=True)
def fresh_memo(monkeypatch):
    """A clean process memo for every test: its libraries come from the run's disk cache (conftest), compiled by
    the first test of the run that needs them."""
    monkeypatch.delenv("DLCC_BACKEND", raising=False)
    runtime.clear_memo()
    yield
    runtime.clear_memo()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private, empty disk cache: for the tests of the cache and of the compiler itself."""
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def compiler_calls(monkeypatch):
    """The argument lists of every compiler invocation during the test (the compiler still runs)."""
    calls = []
    real = build._run_compiler
    monkeypatch.setattr(build, "_run_compiler", lambda cc, a: (calls.append(a), real(cc, a)))
    return calls


def inputs(robot, task, redundancy, options=None, m=None):
    structure = structure_of(robot, task, redundancy)
    p = robot.parameter_vector()
    stall, no_load = robot.motor_vectors()
    t = task.times() if m is None else np.arange(m) * (task.duration / m)
    args = dict(q0=start_configuration(get_model(structure), p, task), t=t[None, :], p=p,
                waypoints=task.waypoint_matrix(), durations=np.array(task.durations),
                trial_load=1.0 if options is None else options.trial_load, stall=stall, no_load=no_load)
    return structure, args


def as_arrays(out):
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def assert_bitwise(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def assert_agree(a, b, rtol=1e-12, well_conditioned=1e-2):
    """a ≈ b for two independent implementations (b the reference), normwise per output.

    To rtol at the points where J_a is well conditioned (det_ratio ≥ well_conditioned), to rtol / det_ratio at the
    others (the solve's rounding grows with the condition number); the residual (rounding noise) to rtol absolute;
    the load intervals where the load torque is not itself rounding noise.
    """
    ratio = b["det_ratio"].ravel()
    good = ratio >= well_conditioned
    for k in MOTION:
        x, y = a[k], b[k]
        scale = np.max(np.abs(y))
        err = np.max(np.abs(x - y), axis=0)
        assert np.all(err[good] <= rtol * scale), (k, err[good].max() / scale)
        assert np.all(err <= rtol * scale / np.minimum(ratio, 1.0)), k
    assert np.max(np.abs(a["residual"] - b["residual"])) <= rtol
    tau_l = b["tau_l"]
    significant = (np.abs(tau_l) >= 1e-3 * np.max(np.abs(tau_l), axis=1, keepdims=True)) & good[None, :]
    assert np.array_equal(a["code"][significant], b["code"][significant])
    hi_a, hi_b = a["c_hi"][significant], b["c_hi"][significant]
    assert np.allclose(hi_a, hi_b, rtol=1e-9, atol=0)


def m_load(robot, task, redundancy, options, out):
    return assemble("x", robot, task, redundancy, options, {k: np.asarray(v, dtype=float).T for k, v in out.items()}
                    ).m_load


def two_link_random(rng):
    robot = random_robot(2, rng)
    r = 0.6 * robot.reach
    task = Task(waypoints=((r, 0.0, 0.0, 0.0), (0.4 + r * math.cos(0.3), 0.3 + r * math.sin(0.3), 0.4, 0.3)),
                durations=(float(rng.uniform(1.5, 3.0)),), grid=40)
    return robot, task, Redundancy(BasePosition())


# ---------------------------------------------------------------------------------------------- agreement
@needs_cc
@pytest.mark.parametrize("name", ["case1", "case2"])
def test_paper_cases_agree(cases, name):
    c = cases[name]
    structure, args = inputs(c.robot, c.task, c.redundancy, c.options)
    compiled = runtime.compiled(structure)
    out_c = compiled(**args)
    out_v = as_arrays(runtime.kernels_for(structure).vm_trajectory(c.task.grid)(**args))
    out_n = numpy_pipeline.trajectory(structure, **args)
    out_ref = as_arrays(get_model(structure).trajectory(c.task.grid)(**args))  # dense-QR reference model
    assert_bitwise(out_c, out_v)  # the same kernels: compiled and VM give the same bits
    assert_agree(out_c, out_n)
    assert_agree(out_c, out_ref)
    loads = [m_load(c.robot, c.task, c.redundancy, c.options, o) for o in (out_c, out_n, out_ref)]
    assert loads[0] > 0
    assert loads[1] == pytest.approx(loads[0], rel=1e-12)
    assert loads[2] == pytest.approx(loads[0], rel=1e-12)
    assert evaluate(c.robot, c.task, c.redundancy, c.options).m_load == loads[0]  # evaluate uses the compiled path


@needs_cc
@pytest.mark.parametrize(("maker", "seed"), [("two_link", 1), ("two_link", 2), ("three_link", 1), ("three_link", 2),
                                             ("elbow_tool_n3", None)])
def test_random_robots_agree(maker, seed):
    rng = np.random.default_rng(seed)
    if maker == "two_link":
        robot, task, red = two_link_random(rng)
    elif maker == "three_link":
        robot, task, red = three_link_case(rng)
    else:
        robot, task, red = elbow_tool_case_n3()  # one fixed elbow/tool case
    structure, args = inputs(robot, task, red)
    out_c = runtime.compiled(structure)(**args)
    out_v = as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args))
    assert_bitwise(out_c, out_v)
    assert_agree(out_c, numpy_pipeline.trajectory(structure, **args))


@needs_cc
@pytest.mark.parametrize(("free_end", "free_start"), [(True, False), (False, False), (True, True)])
def test_path_corrections_agree(cases, free_end, free_start):
    """An optimiser-style corrected path (cubic B-spline offsets of the redundancy variables): compiled = VM to the
    bit, and the independent numpy B-splines agree."""
    import dataclasses

    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    corr = PathCorrection(5, free_end, free_start)
    coef = 0.05 * np.random.default_rng(7).standard_normal((2, corr.count))
    task = dataclasses.replace(c.task, correction=corr, coefficients=tuple(map(tuple, coef)), grid=60)
    structure, args = inputs(c.robot, task, c.redundancy)
    args["coefficients"] = coef
    if free_start:  # the start configuration meets the shifted start (`Task.start_vector`)
        model = get_model(structure)
        start = np.asarray(model.kinematics(q=args["q0"], p=args["p"])["task"]).ravel()
        np.testing.assert_allclose(start[2:], np.asarray(task.waypoints[0])[2:] + coef[:, 0], atol=1e-12)
    out_c = runtime.compiled(structure)(**args)
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args)))
    out_n = numpy_pipeline.trajectory(structure, **args)
    assert_agree(out_c, out_n)
    straight = numpy_pipeline.trajectory(structure_of(c.robot, c.task, c.redundancy),
                                         **{k: v for k, v in inputs(c.robot, dataclasses.replace(task, correction=None,
                                                                                                  coefficients=None),
                                                                    c.redundancy)[1].items()})
    assert np.max(np.abs(out_n["q"] - straight["q"])) > 1e-3  # the correction does move the joints


@needs_cc
def test_one_library_serves_every_grid(cases, cache, compiler_calls):
    c = cases["case2"]
    calls = compiler_calls
    structure = structure_of(c.robot, c.task, c.redundancy)
    for m in (1, 2, 3, 17, 250):
        _, args = inputs(c.robot, c.task, c.redundancy, m=m)
        out = trajectory_function(get_model(structure), m)(**args)
        assert out["q"].shape == (5, m)
        assert_bitwise(out, as_arrays(runtime.kernels_for(structure).vm_trajectory(m)(**args)))
    assert len(calls) == 1


# ---------------------------------------------------------------------------------------------- cache
@needs_cc
def test_cache_reused_and_invalidated(cases, cache, compiler_calls, monkeypatch):
    c = cases["case1"]
    calls = compiler_calls
    structure = structure_of(c.robot, c.task, c.redundancy)
    first = runtime.compiled(structure)
    assert len(calls) == 1 and not first.info.cached
    assert first.info.path.is_relative_to(cache)

    runtime.clear_memo()  # a new process: only the disk cache is left
    second = runtime.compiled(structure)
    assert len(calls) == 1 and second.info.cached and second.info.path == first.info.path
    # found through the index without building the SX kernels, and it computes the same
    assert "_hoisted" not in vars(second.kernels)
    _, args = inputs(c.robot, c.task, c.redundancy)
    assert_bitwise(second(**args), first(**args))

    runtime.clear_memo()  # another model structure: its own library
    other = Structure(structure.n, structure.redundancy, structure.segments, "quintic")
    assert runtime.compiled(other).info.key != first.info.key
    assert len(calls) == 2

    runtime.clear_memo()  # differing only in the support layout (the index once mixed these up: a segfault)
    with_support = Structure(structure.n, structure.redundancy, structure.segments, support=SupportLayout(4, False))
    supported = runtime.compiled(with_support)
    assert len(calls) == 3 and supported.info.key != first.info.key
    assert supported.name_out() != first.name_out()

    # differing only in the motor model, which h(q) does not show (the index once mixed these up: the box model's
    # structure loaded the line model's library and gave its numbers)
    runtime.clear_memo()
    box = dataclasses.replace(structure, motor_model="box")
    boxed = runtime.compiled(box)
    assert len(calls) == 4 and boxed.info.key != first.info.key
    out_box = boxed(**args)
    assert_bitwise(out_box, as_arrays(runtime.kernels_for(box).vm_trajectory(c.task.grid)(**args)))
    assert not np.array_equal(out_box["c_hi"], first(**args)["c_hi"])  # the arm moves: the two bands differ

    runtime.clear_memo()  # the Python code changes but generates the same source: the same library, no compiler
    monkeypatch.setattr(build, "code_hash", lambda *folders: "edited")
    same = runtime.compiled(structure)
    assert len(calls) == 4 and same.info.key == first.info.key

    runtime.clear_memo()  # the model's code changes (any change of the generated source): rebuilt
    real_driver = csource._driver
    monkeypatch.setattr(csource, "_driver", lambda k: real_driver(k) + "\n/* changed */\n")
    monkeypatch.setattr(build, "code_hash", lambda *folders: "edited again")
    changed = runtime.compiled(structure)
    assert len(calls) == 5 and changed.info.key != first.info.key


def test_a_structure_another_process_is_building_is_waited_for(cases, cache, monkeypatch):
    """While another process holds a structure's build lock, `build_library` waits, then takes the library that
    process left in the cache instead of building (and compiling) it a second time."""
    import json
    import threading

    c = cases["case1"]
    kernels = Kernels(structure_of(c.robot, c.task, c.redundancy))
    cc, flags = build.find_compiler() or "cc", build.CACHE_FLAGS
    index = cache / "index" / f"{build.lookup_key(kernels, cc, flags)}.json"
    built = []
    monkeypatch.setattr(build, "_build", lambda *a: built.append(a))
    got = []
    with build._locked(index):  # "another process" (flock: another open file, here in this process)
        waiting = threading.Thread(target=lambda: got.append(build.build_library(kernels, cc=cc, directory=cache)))
        waiting.start()
        waiting.join(0.3)
        assert waiting.is_alive()  # blocked on the lock, not building
        (cache / "theirs").mkdir()
        (cache / "theirs" / build.LIBRARY).write_bytes(b"")
        index.write_text(json.dumps({"key": "theirs", "rows": [], "outputs": ["q"]}))
    waiting.join(10)
    assert not built and got[0].cached and got[0].key == "theirs"


@needs_cc
def test_compiler_without_an_optional_flag(cases, tmp_path, monkeypatch):
    """A compiler that rejects a speed-only flag still builds the library, without that flag."""
    c = cases["case2"]
    calls = []
    real = build._run_compiler

    def old_compiler(cc, a):
        calls.append(a)
        if "-fno-semantic-interposition" in a:
            raise CodegenError("cc: error: unrecognized command-line option")
        real(cc, a)

    monkeypatch.setattr(build, "_run_compiler", old_compiler)
    kernels = runtime.kernels_for(structure_of(c.robot, c.task, c.redundancy))
    info = build.build_library(kernels, directory=tmp_path)
    assert info.path.exists() and len(calls) == 2 and "-fno-semantic-interposition" not in calls[1]
    _, args = inputs(c.robot, c.task, c.redundancy)
    assert_bitwise(runtime.CompiledTrajectory(kernels, info)(**args),
                   as_arrays(kernels.vm_trajectory(c.task.grid)(**args)))


def test_cache_dir_respects_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("DLCC_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert build.cache_dir() == tmp_path / "xdg" / "dlcc"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert build.cache_dir() == tmp_path / "home" / ".cache" / "dlcc"
    monkeypatch.setenv("DLCC_CACHE_DIR", str(tmp_path / "own"))
    assert build.cache_dir() == tmp_path / "own"


def test_no_compiler_falls_back_to_vm_once(cases, cache, monkeypatch, caplog):
    c = cases["case1"]
    monkeypatch.setenv("CC", "/nonexistent/cc")
    structure, args = inputs(c.robot, c.task, c.redundancy)
    with caplog.at_level(logging.WARNING, logger="dlcc"):
        fn = trajectory_function(get_model(structure), c.task.grid)
        trajectory_function(get_model(structure), c.task.grid)
    assert [r.name for r in caplog.records] == ["dlcc"]
    assert "virtual machine" in caplog.records[0].getMessage()
    out = as_arrays(fn(**args))
    if HAVE_CC:
        monkeypatch.delenv("CC")
        assert_bitwise(runtime.compiled(structure)(**args), out)


# ---------------------------------------------------------------------------------------------- export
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


# ---------------------------------------------------------------------------------------------- pieces
def test_block_solve_matches_dense_solve(cases):
    import casadi as ca

    for c in cases.values():
        model = get_model(structure_of(c.robot, c.task, c.redundancy))
        b = ca.SX.sym("b", model.nq)
        f = ca.Function("f", [model.q, model.params.p, b], [block_solve(model.ja, b), ca.solve(model.ja, b)])
        rng = np.random.default_rng(0)
        for _ in range(5):
            x1, x2 = f(rng.normal(size=model.nq), c.robot.parameter_vector(), rng.normal(size=model.nq))
            assert np.allclose(np.asarray(x1), np.asarray(x2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_kernel_loop_reproduces_model_trajectory_bit_for_bit(cases, name):
    """With CasADi's dense solve and libm's sin/cos the fused kernels and driver loop give Model.trajectory's bits:
    only the block solve and the kernels' own sin/cos (trig.py) change rounding."""
    c = cases[name]
    structure, args = inputs(c.robot, c.task, c.redundancy, m=23)
    kernels = Kernels(structure, solve="qr", trig="libm")
    assert_bitwise(as_arrays(kernels.vm_trajectory(23)(**args)),
                   as_arrays(get_model(structure).trajectory(23)(**args)))


@needs_cc
def test_path_correction_is_an_input(cases):
    from dlcc_sym.model.correction import PathCorrection

    c = cases["case2"]
    base, args = inputs(c.robot, c.task, c.redundancy)
    structure = Structure(base.n, base.redundancy, base.segments, base.time_law, PathCorrection(3))
    args["coefficients"] = np.array([[0.01, 0.02, -0.01], [0.0, 0.01, 0.02]])
    fn = runtime.compiled(structure)
    assert fn.name_in()[-1] == "coefficients"
    out = fn(**args)
    assert_bitwise(out, as_arrays(runtime.kernels_for(structure).vm_trajectory(c.task.grid)(**args)))
    assert_agree(out, as_arrays(get_model(structure).trajectory(c.task.grid)(**args)))


@needs_cc
@pytest.mark.parametrize("law", ["linear", "trapezoid"])
def test_structurally_zero_outputs_stay_in_place(cases, law):
    """Under the linear law qddot of the holonomic part is structurally zero: the compiled driver must still put
    every entry in its row (a sparse output once shifted the nonzeros and left garbage in the last row)."""
    import dataclasses

    c = cases["case1"]
    task = dataclasses.replace(c.task, time_law=law)
    structure, args = inputs(c.robot, task, c.redundancy, c.options)
    out_c = runtime.compiled(structure)(**args)
    out_ref = as_arrays(get_model(structure).trajectory(task.grid)(**args))
    for k in ("qdot", "qddot", "tau_nl", "tau_l"):
        assert np.allclose(out_c[k], out_ref[k], rtol=1e-10, atol=1e-10), k


@needs_cc
def test_export_from_a_config_builds_and_agrees(tmp_path, capsys):
    """`dlcc codegen CONFIG` exports that config's model; its example prints the m_load that `dlcc run` computes."""
    from pathlib import Path

    from dlcc_sym.io import config

    path = Path(__file__).resolve().parents[2] / "examples" / "three_link.toml"
    assert cli_main(["codegen", str(path), "--out", str(tmp_path / "c")]) == 0
    subprocess.run(["make", "-s", "-C", str(tmp_path / "c")], check=True, capture_output=True)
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


@needs_cc
@pytest.mark.parametrize(("law", "grid"), [("trapezoid", 72), ("trapezoid", 77), ("cubic", 72)])
def test_jumps_agree(law, grid):
    """A three-segment path whose knees and waypoints fall on grid points (72: the both-sides check there) or
    inside integrator steps (77: the split restart step): compiled = VM to the bit, = the reference model with
    the same dense solve and libm's sin/cos to the bit, and the independent numpy pipeline agrees, its jump flags
    included."""
    import dataclasses
    from pathlib import Path

    from dlcc_sym.io import config

    c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    task = dataclasses.replace(c.task, time_law=law, grid=grid)
    structure, args = inputs(c.robot, task, c.redundancy)
    out_c = runtime.compiled(structure)(**args)
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(grid)(**args)))
    assert_bitwise(as_arrays(Kernels(structure, solve="qr", trig="libm").vm_trajectory(grid)(**args)),
                   as_arrays(get_model(structure).trajectory(grid)(**args)))
    out_n = numpy_pipeline.trajectory(structure, **args)
    assert_agree(out_c, out_n)
    assert np.array_equal(out_c["jump"], out_n["jump"])
    on_jump = (out_c["jump"] == ON_JUMP).sum()
    assert on_jump == {("trapezoid", 72): 8, ("cubic", 72): 2, ("trapezoid", 77): 0}[law, grid]


@needs_cc
def test_support_limits_agree_compiled_vm_and_model():
    """A robot with a support polygon and traction on a path with acceleration jumps on grid points: the compiled
    library (with its `support` input and DLCC_NC capacity columns) equals the VM to the bit, and the VM with the
    dense solve equals the reference model's trajectory Function to the bit, every output (tip-over and traction
    intervals, the ZMP, normal loads, the both-sides check) included."""
    import dataclasses
    from pathlib import Path

    from dlcc_sym.io import config
    from dlcc_sym.model.support import Support
    from dlcc_sym.pipeline.evaluate import Options, trajectory_inputs

    c = config.load(Path(__file__).resolve().parents[2] / "examples" / "multi_waypoint.toml")
    sup = Support(((0.0, -0.25), (0.0, 0.25), (0.5, 0.2), (0.5, -0.2)), h_base=0.25, h_arm=0.6, margin=0.01, mu=0.7)
    robot = dataclasses.replace(c.robot, support=sup)
    task = dataclasses.replace(c.task, time_law="trapezoid", grid=72)
    structure = structure_of(robot, task, c.redundancy)
    model = get_model(structure)
    args = trajectory_inputs(robot, task, Options(), start_configuration(model, robot.parameter_vector(), task))
    out_c = runtime.compiled(structure)(**args)
    assert out_c["c_hi"].shape[0] == len(model.limits.columns) == robot.n + 2 + 4 + 3
    assert out_c["jump"].sum() > 0
    assert_bitwise(out_c, as_arrays(runtime.kernels_for(structure).vm_trajectory(task.grid)(**args)))
    assert_bitwise(as_arrays(Kernels(structure, solve="qr", trig="libm").vm_trajectory(task.grid)(**args)),
                   as_arrays(model.trajectory(task.grid)(**args)))
