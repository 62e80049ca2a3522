"""Cross-checks of the package's Newton–Euler dynamics against independent derivations.

Nothing here reuses the package's `Geometry` or Newton–Euler code: the kinetic energy, its Lagrange equations, the
virtual-work mapping of the wheel and lateral forces, the paper's closed-form eqs 27–28 and the power balance are
all written out below. The package is only called through `Model(...).dynamics`.

Virtual-work mapping used for the base (derived here, not taken from the package). With e = (cos θ0, sin θ0),
ν = (−sin θ0, cos θ0), de/dθ0 = ν, dν/dθ0 = −e and G = F − l0 e:
    δG = δF − l0 δθ0 ν,
    right wheel at G − b ν:  δ = δF − l0 δθ0 ν + b δθ0 e,   work of F_R e:   F_R (e·δF + b δθ0),
    left wheel at G + b ν:   δ = δF − l0 δθ0 ν − b δθ0 e,   work of F_L e:   F_L (e·δF − b δθ0),
    lateral force F_lat ν (along the axle, through G or either contact point, whose ν-displacements agree):
                             work F_lat (ν·δF − l0 δθ0).
So Q_F = (F_R + F_L) e + F_lat ν and Q_θ0 = b (F_R − F_L) − l0 F_lat; arm joint torques act on the relative angles
only (the reaction −τ1 on the base is internal to the θ0 coordinate), so they add nothing to Q_F, Q_θ0.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np
import pytest
from conftest import random_robot

from dlcc_sym import JointAngles, Model, Redundancy, Robot, Structure

NS = (1, 2, 3)
N_STATES = 8
TOL = 1e-10


# ---------------------------------------------------------------------------------------------------- helpers
@functools.cache
def model(n: int) -> Model:
    """A model for n links; the dynamics does not depend on the redundancy choice."""
    return Model(Structure(n, Redundancy(JointAngles(tuple(range(1, n + 1))))))


def random_state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arbitrary q, qd, qdd (not on the no-slip manifold)."""
    nq = n + 3
    q = np.concatenate([rng.uniform(-2.0, 2.0, 2), rng.uniform(-np.pi, np.pi, n + 1)])
    qd = rng.uniform(-2.0, 2.0, nq)
    qdd = rng.uniform(-5.0, 5.0, nq)
    return q, qd, qdd


def call_dynamics(n: int, q, qd, qdd, p, tip_mass: float) -> tuple[np.ndarray, float, np.ndarray]:
    tau, lateral, speeds = model(n).dynamics(q, qd, qdd, p, tip_mass)
    return np.asarray(tau).ravel(), float(lateral), np.asarray(speeds).ravel()


def rel_err(a: np.ndarray, b: np.ndarray, scale: float) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / max(scale, 1.0)


MAX_ERR: dict[str, float] = {}


def record(key: str, err: float) -> None:
    MAX_ERR[key] = max(MAX_ERR.get(key, 0.0), err)


@pytest.fixture(scope="module", autouse=True)
def _print_max_errors():
    yield
    for key in sorted(MAX_ERR):
        print(f"max relative error {key}: {MAX_ERR[key]:.3e}")


# ---------------------------------------------------------------------------------------------------- own model
@functools.cache
def lagrange(n: int) -> ca.Function:
    """(q, qd, qdd, p, tip_mass) -> T, Q = d/dt ∂T/∂qd − ∂T/∂q, dT/dt, lateral velocity of G.

    Own geometry from q = (x_f, y_f, θ0, θ1..θn) and p in `Robot.parameter_vector()` order:
    p = (l0, m_b, I_b, r, b, m_ee, then per link (l_i, m_i, com_i, I_i)).
    """
    nq = n + 3
    q = ca.SX.sym("q", nq)
    qd = ca.SX.sym("qd", nq)
    qdd = ca.SX.sym("qdd", nq)
    p = ca.SX.sym("p", 6 + 4 * n)
    m_tip = ca.SX.sym("m_tip")
    l0, m_b, i_b = p[0], p[1], p[2]
    th0 = q[2]
    f_pt = ca.vertcat(q[0], q[1])
    g_pt = f_pt - l0 * ca.vertcat(ca.cos(th0), ca.sin(th0))

    def vel(pos: ca.SX) -> ca.SX:
        return ca.mtimes(ca.jacobian(pos, q), qd)

    g_dot = vel(g_pt)
    kin = 0.5 * m_b * ca.sumsqr(g_dot) + 0.5 * i_b * qd[2] ** 2
    angle = th0
    rate = qd[2]
    joint = f_pt
    for i in range(n):
        length, mass, com, inertia = p[6 + 4 * i], p[7 + 4 * i], p[8 + 4 * i], p[9 + 4 * i]
        angle = angle + q[3 + i]
        rate = rate + qd[3 + i]
        direction = ca.vertcat(ca.cos(angle), ca.sin(angle))
        c_i = joint + com * direction
        kin = kin + 0.5 * mass * ca.sumsqr(vel(c_i)) + 0.5 * inertia * rate**2
        joint = joint + length * direction
    kin = kin + 0.5 * m_tip * ca.sumsqr(vel(joint))

    dt_dqd = ca.gradient(kin, qd)
    dt_dq = ca.gradient(kin, q)
    ddt_dt_dqd = ca.mtimes(ca.jacobian(dt_dqd, q), qd) + ca.mtimes(ca.jacobian(dt_dqd, qd), qdd)
    gen_force = ddt_dt_dqd - dt_dq
    kin_dot = ca.dot(dt_dq, qd) + ca.dot(dt_dqd, qdd)
    nu = ca.vertcat(-ca.sin(th0), ca.cos(th0))
    v_lat = ca.dot(nu, g_dot)
    return ca.Function("lagrange", [q, qd, qdd, p, m_tip], [kin, gen_force, kin_dot, v_lat])


def own(n: int, q, qd, qdd, p, tip_mass: float) -> tuple[float, np.ndarray, float, float]:
    kin, gen_force, kin_dot, v_lat = lagrange(n)(q, qd, qdd, p, tip_mass)
    return float(kin), np.asarray(gen_force).ravel(), float(kin_dot), float(v_lat)


def base_generalised_forces(th0: float, l0: float, b: float, f_r: float, f_l: float, f_lat: float) -> np.ndarray:
    """(Q_xf, Q_yf, Q_θ0) of the wheel and lateral forces (mapping derived in the module docstring)."""
    e = np.array([np.cos(th0), np.sin(th0)])
    nu = np.array([-np.sin(th0), np.cos(th0)])
    q_f = (f_r + f_l) * e + f_lat * nu
    return np.array([q_f[0], q_f[1], b * (f_r - f_l) - l0 * f_lat])


# ---------------------------------------------------------------------------------------------------- 1. Lagrange
@pytest.mark.parametrize("n", NS)
@pytest.mark.parametrize("tip_mass", [0.0, 3.7])
def test_newton_euler_matches_lagrange(n: int, tip_mass: float) -> None:
    rng = np.random.default_rng(1000 + 10 * n + int(tip_mass > 0))
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=rng.uniform(0.0, 2.0))
        p = robot.parameter_vector()
        q, qd, qdd = random_state(rng, n)
        tau, lateral, _ = call_dynamics(n, q, qd, qdd, p, tip_mass)
        _, gen_force, _, _ = own(n, q, qd, qdd, p, tip_mass)
        scale = float(np.max(np.abs(gen_force)))

        err_arm = rel_err(tau[:n], gen_force[3:], scale)
        record(f"1 lagrange arm n={n}", err_arm)
        assert err_arm < TOL, (n, tip_mass, tau[:n], gen_force[3:])

        r, b, l0 = robot.base.wheel_radius, robot.base.half_track, robot.base.l0
        f_r, f_l = tau[n] / r, tau[n + 1] / r
        q_base = base_generalised_forces(q[2], l0, b, f_r, f_l, lateral)
        err_base = rel_err(q_base, gen_force[:3], scale)
        record(f"1 lagrange base n={n}", err_base)
        assert err_base < TOL, (n, tip_mass, q_base, gen_force[:3])


def test_base_mapping_is_discriminating() -> None:
    """The base check above would catch a swapped wheel pair or a flipped lateral-force sign."""
    n = 2
    rng = np.random.default_rng(7)
    robot = random_robot(n, rng, ee_mass=0.0)
    p = robot.parameter_vector()
    q, qd, qdd = random_state(rng, n)
    tau, lateral, _ = call_dynamics(n, q, qd, qdd, p, 1.0)
    _, gen_force, _, _ = own(n, q, qd, qdd, p, 1.0)
    scale = float(np.max(np.abs(gen_force)))
    r, b, l0 = robot.base.wheel_radius, robot.base.half_track, robot.base.l0
    f_r, f_l = tau[n] / r, tau[n + 1] / r
    assert rel_err(base_generalised_forces(q[2], l0, b, f_r, f_l, lateral), gen_force[:3], scale) < TOL
    assert rel_err(base_generalised_forces(q[2], l0, b, f_l, f_r, lateral), gen_force[:3], scale) > 1e-3
    assert rel_err(base_generalised_forces(q[2], -l0, b, f_r, f_l, lateral), gen_force[:3], scale) > 1e-3
    assert rel_err(base_generalised_forces(q[2], l0, b, f_r, f_l, -lateral), gen_force[:3], scale) > 1e-3


# ---------------------------------------------------------------------------------------------------- 2. eqs 27–28
def paper_taus(q, qd, qdd, robot: Robot, m_l: float, sign_sq: float) -> np.ndarray:
    """Eqs 27–28 for n = 2 (H11..H16, H21..H25), with the ω1² terms H16, H25 multiplied by `sign_sq`.

    sign_sq = +1 is the corrected form, −1 the printed one. lc_i is measured from the proximal joint here.
    """
    (l1, m1, lc1, i1), (l2, m2, lc2, i2) = [(k.length, k.mass, k.com, k.inertia) for k in robot.links]
    th0, th1, th2 = q[2], q[3], q[4]
    xdd_f, ydd_f = qdd[0], qdd[1]
    w1 = qd[2] + qd[3]
    w2 = qd[2] + qd[3] + qd[4]
    w1d = qdd[2] + qdd[3]
    w2d = qdd[2] + qdd[3] + qdd[4]
    mu = m2 * lc2 + m_l * l2
    nu1 = m1 * lc1 + (m2 + m_l) * l1
    h11 = -(nu1 * np.sin(th0 + th1) + mu * np.sin(th0 + th1 + th2))
    h12 = nu1 * np.cos(th0 + th1) + mu * np.cos(th0 + th1 + th2)
    h13 = i2 + m2 * lc2**2 + m_l * l2**2 + l1 * mu * np.cos(th2)
    h14 = -l1 * mu * np.sin(th2)
    h15 = i1 + m1 * lc1**2 + (m2 + m_l) * l1**2 + l1 * mu * np.cos(th2)
    h16 = sign_sq * l1 * mu * np.sin(th2)
    h21 = -mu * np.sin(th0 + th1 + th2)
    h22 = mu * np.cos(th0 + th1 + th2)
    h23 = i2 + m2 * lc2**2 + m_l * l2**2
    h24 = mu * l1 * np.cos(th2)
    h25 = sign_sq * mu * l1 * np.sin(th2)
    tau1 = h11 * xdd_f + h12 * ydd_f + h13 * w2d + h14 * w2**2 + h15 * w1d + h16 * w1**2
    tau2 = h21 * xdd_f + h22 * ydd_f + h23 * w2d + h24 * w1d + h25 * w1**2
    return np.array([tau1, tau2])


@pytest.mark.parametrize("tip_mass", [0.0, 5.0])
def test_paper_eqs_27_28(tip_mass: float) -> None:
    n = 2
    rng = np.random.default_rng(2700 + int(tip_mass))
    printed_errors = []
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=0.0)
        p = robot.parameter_vector()
        q, qd, qdd = random_state(rng, n)
        tau, _, _ = call_dynamics(n, q, qd, qdd, p, tip_mass)
        corrected = paper_taus(q, qd, qdd, robot, tip_mass, +1.0)
        printed = paper_taus(q, qd, qdd, robot, tip_mass, -1.0)
        scale = float(np.max(np.abs(tau[:2])))
        err = rel_err(tau[:2], corrected, scale)
        record("2 eqs 27-28 corrected", err)
        assert err < TOL, (tau[:2], corrected)
        # the printed version differs exactly by the flipped ω1² terms, −2 l1 mu sin(θ2) ω1² in both torques
        mu = robot.links[1].mass * robot.links[1].com + tip_mass * robot.links[1].length
        flip = -2.0 * robot.links[0].length * mu * np.sin(q[4]) * (qd[2] + qd[3]) ** 2
        assert rel_err(printed - tau[:2], [flip, flip], scale) < TOL
        printed_errors.append(rel_err(tau[:2], printed, scale))
    # ... which is not a negligible difference: the printed minus sign does not reproduce the dynamics
    assert max(printed_errors) > 1e-2, printed_errors


# ---------------------------------------------------------------------------------------------------- 3. linearity
@pytest.mark.parametrize("n", NS)
def test_load_torque_is_linear_in_tip_mass(n: int) -> None:
    rng = np.random.default_rng(3000 + n)
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=rng.uniform(0.0, 3.0))
        p = robot.parameter_vector()
        m_ee = robot.ee_mass
        q, qd, qdd = random_state(rng, n)
        tau0, lat0, _ = call_dynamics(n, q, qd, qdd, p, m_ee)
        tau1, lat1, _ = call_dynamics(n, q, qd, qdd, p, m_ee + 1.0)
        unit_tau = tau1 - tau0
        unit_lat = lat1 - lat0
        assert unit_tau.shape == (n + 2,)
        # a unit tip load must change every torque on a generic state (otherwise linearity is vacuous)
        assert np.all(np.abs(unit_tau) > 1e-6), unit_tau
        for a in (1.0, 2.5, 7.0):
            tau_a, lat_a, _ = call_dynamics(n, q, qd, qdd, p, m_ee + a)
            scale = float(np.max(np.abs(np.concatenate([tau_a, tau0, [lat_a, lat0]]))))
            err = rel_err(np.append(tau_a - tau0, lat_a - lat0), a * np.append(unit_tau, unit_lat), scale)
            record(f"3 linearity n={n}", err)
            assert err < TOL, (n, a, tau_a - tau0, a * unit_tau)


# ---------------------------------------------------------------------------------------------------- 4. power
def on_manifold(q: np.ndarray, qd: np.ndarray, l0: float) -> np.ndarray:
    """Adjust θ̇0 so that G has no lateral velocity: ν·Ġ = ν·Ḟ − l0 θ̇0 = 0."""
    nu = np.array([-np.sin(q[2]), np.cos(q[2])])
    qd = qd.copy()
    qd[2] = float(nu @ qd[:2]) / l0
    return qd


@pytest.mark.parametrize("n", NS)
@pytest.mark.parametrize("tip_mass", [0.0, 2.0])
def test_power_balance_on_no_slip_manifold(n: int, tip_mass: float) -> None:
    rng = np.random.default_rng(4000 + 10 * n + int(tip_mass))
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=0.0)
        p = robot.parameter_vector()
        q, qd, qdd = random_state(rng, n)
        qd = on_manifold(q, qd, robot.base.l0)
        tau, lateral, speeds = call_dynamics(n, q, qd, qdd, p, tip_mass)
        _, _, kin_dot, v_lat = own(n, q, qd, qdd, p, tip_mass)
        assert abs(v_lat) < 1e-12
        arm_power = tau[:n] @ qd[3:]
        wheel_power = tau[n:] @ speeds
        scale = max(abs(arm_power), abs(wheel_power), abs(kin_dot))
        err = rel_err(arm_power + wheel_power, kin_dot, scale)
        record(f"4 power n={n}", err)
        assert err < TOL, (n, arm_power, wheel_power, kin_dot)


@pytest.mark.parametrize("n", NS)
def test_power_balance_off_manifold_needs_lateral_work(n: int) -> None:
    """Off the manifold the lateral force works: P_arm + P_wheels + F_lat·(ν·Ġ) = dT/dt, and without it ≠."""
    rng = np.random.default_rng(4500 + n)
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=0.0)
        p = robot.parameter_vector()
        q, qd, qdd = random_state(rng, n)
        tau, lateral, speeds = call_dynamics(n, q, qd, qdd, p, 1.5)
        _, _, kin_dot, v_lat = own(n, q, qd, qdd, p, 1.5)
        power = tau[:n] @ qd[3:] + tau[n:] @ speeds
        scale = max(abs(power), abs(lateral * v_lat), abs(kin_dot))
        err = rel_err(power + lateral * v_lat, kin_dot, scale)
        record(f"4 power off-manifold n={n}", err)
        assert err < TOL, (n, power, lateral * v_lat, kin_dot)
        assert abs(lateral * v_lat) > 1e-6 * scale


@pytest.mark.parametrize("n", NS)
def test_wheel_speeds_from_own_kinematics(n: int) -> None:
    """Wheel rates = forward speed of the contact points G ∓ b ν divided by the wheel radius (right, left)."""
    rng = np.random.default_rng(4800 + n)
    for _ in range(N_STATES):
        robot = random_robot(n, rng, ee_mass=0.0)
        p = robot.parameter_vector()
        q, qd, qdd = random_state(rng, n)
        qd = on_manifold(q, qd, robot.base.l0)
        _, _, speeds = call_dynamics(n, q, qd, qdd, p, 0.0)
        th0, w0 = q[2], qd[2]
        e = np.array([np.cos(th0), np.sin(th0)])
        nu = np.array([-np.sin(th0), np.cos(th0)])
        g_dot = qd[:2] - robot.base.l0 * w0 * nu  # d/dt (F − l0 e) = Ḟ − l0 θ̇0 ν
        assert abs(g_dot @ nu) < 1e-12 * max(1.0, float(np.abs(qd).max()))  # on the manifold: no side slip
        b, r = robot.base.half_track, robot.base.wheel_radius
        right = (g_dot + b * w0 * e) @ e / r  # d/dt (G − b ν) = Ġ + b θ̇0 e
        left = (g_dot - b * w0 * e) @ e / r
        err = rel_err(speeds, [right, left], float(np.max(np.abs([right, left]))))
        record(f"wheel speeds n={n}", err)
        assert err < TOL, (speeds, right, left)
