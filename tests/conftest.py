"""Shared test problems (the paper robot and cases, random robots of n links, the paper's Case 1 as a config file
on a short grid) and the functions tests share: `dlcc` (the command line in-process), `write` (a config file),
`replaced` (a config text with some of its lines changed)."""

from __future__ import annotations

import dataclasses
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from dlcc_sym import Base, BasePosition, ElbowAndToolAngle, JointAngles, Link, Motor, Redundancy, Robot, Task
from dlcc_sym.io.presets import paper_cases, paper_robot
from dlcc_sym.limits import registry
from dlcc_sym.limits.continuous import ContinuousCapacity, ContinuousTorque


def dlcc(*argv: object, capsys) -> tuple[int, str, str]:
    """Run the CLI in-process, as the `dlcc` entry point does: (exit code, stdout, stderr)."""
    from dlcc_sym import cli

    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse: --help, usage errors
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    """`text` written to tmp_path/name."""
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="session", autouse=True)
def private_cache(tmp_path_factory):
    """Compiled libraries go to a per-run cache, not the user's ~/.cache/dlcc. The optimiser's NLPs run uncompiled
    (`optim.nlp_build.COMPILE_ENV`): each test's structure is new to a fresh cache, and compiling one takes longer
    than its solves; tests/optim/test_nlp_build.py checks the compiled path against the uncompiled one. So do the
    guaranteed load's Functions (`pipeline.guaranteed_library.COMPILE_ENV`; their compiled path is checked in
    tests/pipeline/test_guaranteed_library.py). The evaluator never compiles unasked (`background.MODE_ENV` =
    off): a structure the run's cache lacks runs on CasADi's virtual machine, whose bits are the library's
    (tests/compiled/ checks that, structure by structure), so a test of a pipeline, a limit or a command costs no
    compile (one was 5-25 s of gcc per structure, most of the suite's time). A test of the compiled path itself
    asks for it (`compiled_path`: the foreground, as before); tests/compiled/test_background.py checks the
    background."""
    old = {k: os.environ.get(k) for k in ("DLCC_CACHE_DIR", "DLCC_NLP_COMPILE", "DLCC_COMPILE",
                                          "DLCC_GUARANTEED_COMPILE")}
    os.environ["DLCC_CACHE_DIR"] = str(_run_cache(tmp_path_factory))
    os.environ["DLCC_NLP_COMPILE"] = "0"
    os.environ["DLCC_GUARANTEED_COMPILE"] = "0"
    os.environ["DLCC_COMPILE"] = "off"
    yield
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _run_cache(tmp_path_factory) -> Path:
    """This run's cache: under pytest-xdist one for all its workers (their base directories share a parent made for
    this run), so a structure several workers need is compiled once (`build.build_library` locks it) instead of once
    per worker; without xdist the run's own base directory. `DLCC_TEST_CACHE=DIR` keeps one across runs instead
    (repeated runs while developing skip the compiles; the tests of the cache itself use caches of their own)."""
    kept = os.environ.get("DLCC_TEST_CACHE")
    if kept:  # a developer's cache kept across runs (keyed by the generated source, like any cache); CI sets none
        path = Path(kept)
        path.mkdir(parents=True, exist_ok=True)
        return path
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    path = root / "dlcc-cache"
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture()
def compiled_path(monkeypatch):
    """The evaluator's compiled library for this test's structures (compiled in the foreground if the run's cache
    lacks it), instead of the virtual machine the suite runs on otherwise (`private_cache`)."""
    monkeypatch.setenv("DLCC_COMPILE", "wait")
    monkeypatch.delenv("DLCC_BACKEND", raising=False)


@pytest.fixture(scope="session")
def cases():
    return {c.name: c for c in paper_cases()}


@pytest.fixture(scope="session")
def robot():
    return paper_robot()


def random_robot(n: int, rng: np.random.Generator, *, ee_mass: float | None = None) -> Robot:
    """A robot of n links with random geometry, masses, inertias and motors (the shared test factory); the
    end-effector mass random too unless given."""
    links = []
    for _ in range(n):
        length = rng.uniform(0.3, 0.7)
        links.append(Link(length, rng.uniform(1, 8), rng.uniform(0.2, 0.8) * length, rng.uniform(0.01, 0.3)))
    motor = Motor(rng.uniform(40, 120), rng.uniform(2, 6))
    return Robot(links=tuple(links),
                 base=Base(rng.uniform(0.2, 0.5), rng.uniform(20, 80), rng.uniform(0.5, 4), rng.uniform(0.05, 0.2),
                           rng.uniform(0.15, 0.4)),
                 arm_motors=(motor,) * n, wheel_motors=(Motor(30, 25), Motor(35, 20)),
                 ee_mass=rng.uniform(0, 2) if ee_mass is None else ee_mass)


def three_link_case(rng: np.random.Generator | None = None):
    """A 3-link arm: base point F and the distal joint angle prescribed."""
    robot = random_robot(3, rng) if rng is not None else Robot(
        links=(Link.uniform(0.4, 4.0), Link.uniform(0.4, 3.0), Link.uniform(0.3, 2.0)),
        base=Base(0.4, 50.0, 2.0, 0.1, 0.25), arm_motors=(Motor(63.22, 3.5),) * 3,
        wheel_motors=(Motor(30, 25),) * 2)
    red = Redundancy(BasePosition(), JointAngles((3,)))
    task = Task(waypoints=((0.6, 0.1, 0.0, 0.0, 0.6), (1.4, 0.7, 0.5, 0.6, 0.2)), durations=(2.5,), grid=60)
    return robot, task, red


def elbow_tool_case_n3():
    robot = Robot(links=(Link.uniform(0.4, 4.0), Link.uniform(0.4, 3.0), Link.uniform(0.3, 2.0)),
                  base=Base(0.4, 50.0, 2.0, 0.1, 0.25), arm_motors=(Motor(63.22, 3.5),) * 3,
                  wheel_motors=(Motor(30, 25),) * 2)
    red = Redundancy(ElbowAndToolAngle())
    a, b = math.radians(130), math.radians(150)
    task = Task(waypoints=((0.7, 0.0, 0.0, a, b), (1.3, 0.6, 0.8, math.radians(170), math.radians(160))),
                durations=(2.0,), grid=50)
    return robot, task, red


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

GRID = 20


@pytest.fixture()
def case1_file(tmp_path: Path) -> Path:
    """The paper's Case 1 on a 20-point grid, as a config file."""
    text = (EXAMPLES / "paper_case1.toml").read_text()
    text, n = re.subn(r"(?m)^grid = 40", f"grid = {GRID}", text)
    assert n == 1
    path = tmp_path / "case1.toml"
    path.write_text(text)
    return path


def fields_equal(x, y, path: str = "result") -> None:  # noqa: ANN001
    """Assert two results (dataclasses, arrays, lists of them) equal field by field, NaN equal to NaN, naming the
    first field that differs."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        assert type(x) is type(y), path
        for f in dataclasses.fields(x):
            fields_equal(getattr(x, f.name), getattr(y, f.name), f"{path}.{f.name}")
    elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True), path
    elif isinstance(x, tuple | list) and x and dataclasses.is_dataclass(x[0]):
        assert len(x) == len(y), path
        for i, (u, v) in enumerate(zip(x, y, strict=True)):
            fields_equal(u, v, f"{path}[{i}]")
    elif isinstance(x, float) and np.isnan(x):
        assert np.isnan(y), path
    else:
        assert x == y, path


YPP = """<robot name="ypp">
<link name="mount"/>
<joint name="yaw" type="revolute"><parent link="mount"/><child link="l1"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
 <limit effort="40" velocity="3" lower="-3" upper="3"/></joint>
<link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/>
 <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.004"/></inertial></link>
<joint name="shoulder" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2"/>
 <axis xyz="0 1 0"/><limit effort="40" velocity="3" lower="-3" upper="3"/></joint>
<link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="2"/>
 <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial></link>
<joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/>
 <axis xyz="0 1 0"/><limit effort="25" velocity="3" lower="-3" upper="3"/></joint>
<link name="l3"><inertial><origin xyz="0.15 0 0"/><mass value="1"/>
 <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial></link>
<joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.3 0 0"/></joint>
<link name="tool"/>
</robot>"""
"""A three-joint yaw-pitch-pitch URDF arm (masses 2, 2, 1 kg; efforts 40, 40, 25 N·m), for tests of URDF arms
that need no example-robot-data."""


def replaced(text: str, *pairs: tuple[str, str]) -> str:
    """`text` with each (old, new) of `pairs` replaced; every old must be there (a test edits what it means to)."""
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    return text


# --- a second whole-path limit for the optimisers' tests: a continuous torque 0.8 times the robot's, listed after
# the registry's own (`registry.PATH_LIMIT_TYPES`), with rows and results of its own. Neither NLP names it: with
# it, an NLP's optimum must be that of the robot whose continuous torques are 0.8 times as large.
TIGHT = 0.8
"""The second limit's bound, as a share of the robot's continuous torques."""


@dataclasses.dataclass(frozen=True)
class _TightCapacity(ContinuousCapacity):
    key = "tight_continuous"


@dataclasses.dataclass(frozen=True)
class TightContinuous(ContinuousTorque):
    """The robot's continuous torques times TIGHT, as a whole-path limit of its own kind."""

    name = "tight_continuous"
    nlp_key = "tight"
    share = TIGHT

    @classmethod
    def for_robot(cls, robot):  # noqa: ANN001, ANN206
        lim = ContinuousTorque.for_robot(robot)
        return None if lim is None else cls(tuple(TIGHT * v for v in lim.continuous), lim.dwell)

    def reduce(self, motion):  # noqa: ANN001, ANN201
        cap = super().reduce(motion)
        return _TightCapacity(**{f.name: getattr(cap, f.name) for f in dataclasses.fields(cap)})


@pytest.fixture
def second_path_limit(monkeypatch):
    """TightContinuous listed after the registry's whole-path limits for the test's duration."""
    monkeypatch.setattr(registry, "PATH_LIMIT_TYPES", (*registry.PATH_LIMIT_TYPES, TightContinuous))
    return TightContinuous
