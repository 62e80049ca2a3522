"""The symbolic model: one object per model structure, holding the CasADi Functions of every stage.

Structure (built once): number of links n, the redundancy constraints, the number of path segments, the time law.
Numbers (Function inputs): robot parameters p, motor constants, waypoints, durations, the time grid, the trial load.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca

from ..errors import ParameterError
from ..limits.limits import (
    AFTER,
    AT_END,
    AT_START,
    BEFORE,
    NO_SIDE,
    ON_JUMP,
    REST_AFTER,
    REST_BEFORE,
    LimitSet,
    PointState,
    jump_select_function,
)
from ..limits.motors import MotorBand, NoLoadSpeed
from ..limits.traction import Traction
from ..model.arm import PlanarArm
from ..model.correction import PathCorrection
from ..model.dynamics import base_newton_euler
from ..model.kinematics import normal, unit
from ..model.redundancy import Redundancy
from ..model.support import SupportSymbols
from ..model.timelaw import SPLINE, SplineLaw, breakpoint_fractions, check_time_law, knot_fractions, profile
from .steps import JUMP_TOL, RESTART_RATIO, WINDOW_MARGIN, hermite_step, substeps

LEADING_INPUTS = ("stall", "no_load")
"""The limits' inputs every structure has (its motors'), which the whole-trajectory inputs take before the task's
optional ones (`Model.trajectory_inputs`); the others follow those."""

@dataclass(frozen=True)
class Structure:
    """What fixes the symbolic model; two equal structures give identical Functions.

    limits : the limit set (`limits.LimitSet`: each limit with its shape, e.g. the support's layout, the motors'
        model; `registry.limits_for(robot)`); None: the motors of eq 16 and their no-load speed alone.
    arm : the arm kind (`arm.PlanarArm`, `spatial.SpatialArm`); None: the planar arm of n links.
    """

    n: int
    redundancy: Redundancy
    segments: int = 1
    time_law: str | SplineLaw = "cubic"
    """A fixed law's name, or a spline law's shape (`SplineLaw`: its coefficients are the input "law")."""
    correction: PathCorrection | None = None
    limits: LimitSet | None = None
    arm: object | None = None

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ParameterError("n: the arm needs at least one link")
        if self.arm is not None and self.arm.n != self.n:
            raise ParameterError(f"n = {self.n} but the arm has {self.arm.n} joints")
        if self.segments < 1:
            raise ParameterError("segments: a path needs at least one segment")
        if self.limits is None:
            object.__setattr__(self, "limits", LimitSet((MotorBand(), NoLoadSpeed()), self.n))
        if self.limits.n != self.n:
            raise ParameterError(f"n = {self.n} but the limit set is for {self.limits.n} joints")
        if self.limits.input_names[:len(LEADING_INPUTS)] != LEADING_INPUTS:
            raise ParameterError(f"limits: the set must read {', '.join(LEADING_INPUTS)} first (the motors' limits)")
        check_time_law(self.time_law)
        if self.time_law == SPLINE:
            raise ParameterError("time_law: a structure's spline law is its shape, SplineLaw(count)")
        self.redundancy.check_size(self.n, self.kind.task_dim, spatial=self.kind.kind == "spatial")

    @property
    def kind(self):  # noqa: ANN201 (an arm kind: PlanarArm or spatial.SpatialArm)
        """The arm kind: `arm`, or the planar arm of n links."""
        return self.arm if self.arm is not None else PlanarArm(self.n)


@dataclass
class Model:
    """CasADi Functions of the mobile manipulator for one `Structure`.

    Joint vector q = (x_f, y_f, theta0, q_1..q_n); task vector X = (tool point, X_z) with the tool point's
    `task_dim` coordinates (x_e, y_e for a planar arm; x_e, y_e, z_e for a spatial one) and X_z the redundancy
    variables; torque/joint vector order: arm joints 1..n, wheel_right, wheel_left.
    """

    structure: Structure
    _cache: dict = field(default_factory=dict, repr=False)
    linear_solve: Callable[[ca.SX, ca.SX], ca.SX] = field(default=ca.solve, repr=False, compare=False)
    """How J_a x = b is solved symbolically (eqs 8–9); `codegen.block_solve` is a sparsity-exploiting variant."""

    def __post_init__(self) -> None:
        s = self.structure
        n = s.n
        self.n = n
        self.nq = n + 3
        self.nx = n + 2  # nq − 1 (the no-slip row): the tool point and the redundancy variables
        self.arm = arm = s.kind
        self.task_dim = arm.task_dim
        self.nr = self.nx - self.task_dim  # the redundancy variables, after the tool's coordinates
        self.q = ca.SX.sym("q", self.nq)
        self.qd = ca.SX.sym("qd", self.nq)
        self.qdd = ca.SX.sym("qdd", self.nq)
        self.params = arm.parameters()
        self.geo = arm.geometry(self.q, self.params)
        self.task_labels = tuple(arm.position_labels) + s.redundancy.labels(n)
        self.task_angular = (False,) * arm.task_dim + s.redundancy.angular(n)
        self.h = ca.vertcat(self.geo.tip, s.redundancy.expression(self.geo))
        self.jc = self.geo.no_slip_row()
        self.ja = ca.vertcat(ca.jacobian(self.h, self.q), self.jc)
        self.det = ca.det(self.ja)
        rows = [ca.sumsqr(self.ja[i, :]) for i in range(self.nq)]
        # |det| / product of row norms (Hadamard ratio) is scale-free in [0, 1]: 0 singular, 1 orthogonal rows
        self.det_ratio = ca.fabs(self.det) / ca.sqrt(math.prod(rows))
        assert s.limits is not None
        self.limits: LimitSet = s.limits
        self.limit_inputs = self.limits.symbols()  # by name, made once: `PointState.inputs`
        lay = self.limits.support_layout  # with a support's limit, the model builds the base's balance for it
        self.support = None if lay is None else SupportSymbols.of(lay, self.limit_inputs["support"])

    @property
    def limit_names(self) -> list[str]:
        """The limits' inputs besides the trial load (`LimitSet.input_names`): stall, no_load[, support]."""
        return list(self.limits.input_names)

    def limit_symbols(self) -> list[ca.SX]:
        """The symbols of `limit_names`, in order."""
        return [self.limit_inputs[name] for name in self.limit_names]

    # ---------------------------------------------------------------- kinematics
    @cached_property
    def kinematics(self) -> ca.Function:
        """(q, p) -> task vector h(q), tip, mount F, centre G, joint positions (2 x (n+1)), J_a, det J_a."""
        g = self.geo
        return ca.Function(
            "kinematics",
            [self.q, self.params.p],
            [self.h, g.tip, g.mount, g.centre, ca.horzcat(*g.joints), self.ja, self.det, self.det_ratio],
            ["q", "p"],
            ["task", "tip", "mount", "centre", "joints", "ja", "det", "det_ratio"],
        )

    def rates_expr(self, xd: ca.SX, xdd: ca.SX) -> tuple[ca.SX, ca.SX]:
        """qdot and qddot from eqs 8 and 9; Jdot_a·qdot by jtimes on J_a·v with v held fixed."""
        qdot = self.qdot_expr(xd)
        jdot_v = ca.jtimes(ca.mtimes(self.ja, self.qd), self.q, self.qd)
        jdot_qdot = ca.substitute(jdot_v, self.qd, qdot)
        qddot = self.linear_solve(self.ja, ca.vertcat(xdd, 0) - jdot_qdot)
        return qdot, qddot

    @cached_property
    def rates(self) -> ca.Function:
        """(q, xd, xdd, p) -> qdot, qddot (eqs 8–9)."""
        xd = ca.SX.sym("xd", self.nx)
        xdd = ca.SX.sym("xdd", self.nx)
        qdot, qddot = self.rates_expr(xd, xdd)
        return ca.Function("rates", [self.q, xd, xdd, self.params.p], [qdot, qddot],
                           ["q", "xd", "xdd", "p"], ["qdot", "qddot"])

    # ---------------------------------------------------------------- dynamics
    def torques_expr(self, qd: ca.SX, qdd: ca.SX, tip_mass: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        arm = self.arm.wrench(self.geo, qd, qdd, tip_mass)
        base = base_newton_euler(self.geo, qd, qdd, arm)
        return ca.vertcat(arm.tau, base.wheel_torques), base.lateral, base.wheel_speeds

    def state_expr(self, qd: ca.SX, qdd: ca.SX, trial: ca.SX) -> PointState:
        """Everything the limits read at a point with rates qd, qdd: both Newton–Euler passes (eqs 10–15, without
        the load and with the trial load at the tip), the motor speeds, the bodies' accelerations."""
        m_ee = self.params.m_ee
        arm0 = self.arm.wrench(self.geo, qd, qdd, m_ee)
        base0 = base_newton_euler(self.geo, qd, qdd, arm0)
        arm1 = self.arm.wrench(self.geo, qd, qdd, m_ee, trial)
        base1 = base_newton_euler(self.geo, qd, qdd, arm1)
        tau_nl = ca.vertcat(arm0.tau, base0.wheel_torques)
        tau_all = ca.vertcat(arm1.tau, base1.wheel_torques)
        force_nl = ca.vertcat(base0.right, base0.left)
        bal = None if self.support is None else self.arm.balance(self.geo, self.support, base0, arm0)
        return PointState(self.geo, tau_nl, tau_all - tau_nl, ca.vertcat(qd[3:], base0.wheel_speeds), force_nl,
                          ca.vertcat(base1.right, base1.left) - force_nl, base0.lateral, base1.lateral - base0.lateral,
                          trial, self.limit_inputs, bal)

    def balance_outputs(self, state: PointState) -> dict[str, ca.SX]:
        """With a support: the ZMP without load and the load's own ZMP (G + Q1/w1: for a planar arm
        tip − h_arm·a_tip/g), world frame, and with traction the normal loads without load (per contact in
        `Support.contact_order`; piecewise affine in the load, so no per-load part) and the longitudinal wheel
        forces without load and per trial load; the ground's normal force without load (W0,
        `weight_nl`) and per kg of load (w1, `weight_l`). ZMP at load m: (W0·zmp_nl + m·w1·zmp_load) / (W0 + m·w1).
        """
        if self.support is None:
            return {}
        bal = state.balance
        assert bal is not None
        w0, q0, w1, q1 = bal.w0, bal.q0, bal.w1, bal.q1
        heading = self.geo.theta[0]
        e, nu = unit(heading), normal(heading)  # base-frame moments back in the world frame
        out = {"zmp_nl": self.geo.centre + (e * q0[0] + nu * q0[1]) / w0,
               "zmp_load": self.geo.centre + (e * q1[0] + nu * q1[1]) / w1, "weight_nl": w0, "weight_l": w1}
        traction = self.limits.find(Traction)
        if traction is not None:
            out.update(normal_nl=traction.normal_loads(state), wheel_force_nl=state.wheel_force_nl,
                       wheel_force_l=state.wheel_force_l)
        return out

    @cached_property
    def dynamics(self) -> ca.Function:
        """(q, qd, qdd, p, tip_mass) -> tau (arm joints, wheel_right, wheel_left), lateral force, wheel speeds."""
        m = ca.SX.sym("tip_mass")
        tau, lateral, speeds = self.torques_expr(self.qd, self.qdd, m)
        return ca.Function("dynamics", [self.q, self.qd, self.qdd, self.params.p, m], [tau, lateral, speeds],
                           ["q", "qd", "qdd", "p", "tip_mass"], ["tau", "lateral", "wheel_speeds"])

    # ---------------------------------------------------------------- task reference
    def task_symbols(self) -> tuple[list[ca.SX], list[str]]:
        """Fresh symbols of the task inputs: waypoints, durations, with a path correction its coefficients, with a
        spline time law its coefficients ("law")."""
        syms = [ca.SX.sym("waypoints", self.nx, self.structure.segments + 1),
                ca.SX.sym("durations", self.structure.segments)]
        names = ["waypoints", "durations"]
        corr = self.structure.correction
        if corr is not None:
            syms.append(ca.SX.sym("coefficients", self.nr, corr.count))
            names.append("coefficients")
        law = self.structure.time_law
        if isinstance(law, SplineLaw):
            syms.append(ca.SX.sym("law", law.count))
            names.append("law")
        return syms, names

    def _task_extras(self, extra: tuple[ca.SX, ...]) -> tuple[ca.SX | None, ca.SX | None]:
        """The optional task inputs after waypoints and durations, in `task_symbols`' order: (coefficients or
        None, law or None)."""
        rest = list(extra)
        c = rest.pop(0) if self.structure.correction is not None and rest else None
        law = rest.pop(0) if isinstance(self.structure.time_law, SplineLaw) and rest else None
        if rest:
            raise ParameterError(f"the reference got {len(extra)} optional task inputs; this structure has "
                                 f"{len(self.task_symbols()[1]) - 2}")
        return c, law

    def segment_edges(self, d: ca.SX) -> list[list[ca.SX]]:
        """Per segment, the instants that bound its time law's pieces: its start, the law's knees, its end (the
        next segment's start, the same expression). T is the durations added left to right."""
        fractions = breakpoint_fractions(self.structure.time_law)
        out, start = [], 0
        for i in range(self.structure.segments):
            end = start + d[i]
            out.append([start, *[start + fr * d[i] for fr in fractions[1:]], end])
            start = end
        return out

    def reference_expr(self, t: ca.SX, w: ca.SX, d: ca.SX, *extra: ca.SX, side: str = "after"
                       ) -> tuple[ca.SX, ca.SX, ca.SX]:
        """X, Xdot, Xddot at time t on straight segments between the waypoints (columns of w), durations d, plus
        the path correction of the redundancy variables (if the structure has one); `extra`: the optional task
        inputs in `task_symbols`' order (the correction's coefficients, a spline law's coefficients).

        Where the acceleration jumps (a waypoint, a trapezoid knee) the rates are one-sided limits: `side`
        "after" (the evaluator's own convention) gives each piece [start, end) and the path's last piece
        [start, T], so an instant belongs to the piece that starts there and T to the last segment; "before"
        gives each piece (start, end], the limits from the left (t = 0 is then rest). Ownership is decided on the
        instants themselves, each edge widened by JUMP_TOL·T against the rounding of t, so a grid point on a
        knee up to rounding still gets the chosen side.
        """
        if side not in ("after", "before"):
            raise ParameterError(f"side must be 'after' or 'before', got {side!r}")
        c, law = self._task_extras(extra)
        if isinstance(self.structure.time_law, SplineLaw) and law is None:
            raise ParameterError("this model has a spline time law: give its coefficients (law)")
        edges = self.segment_edges(d)
        tol = JUMP_TOL * edges[-1][-1]
        x = w[:, 0]
        xd = ca.SX.zeros(self.nx)
        xdd = ca.SX.zeros(self.nx)
        for i, seg in enumerate(edges):
            last = i == self.structure.segments - 1
            active = []
            for j, (lo, hi) in enumerate(zip(seg[:-1], seg[1:], strict=True)):
                if side == "after":
                    end_ok = t <= hi + tol if last and j == len(seg) - 2 else t < hi - tol
                    active.append(ca.logic_and(t >= lo - tol, end_ok))
                else:
                    active.append(ca.logic_and(t > lo + tol, t <= hi + tol))
            s, ds, dds = profile(self.structure.time_law, (t - seg[0]) / d[i], active=active, coefficients=law)
            delta = w[:, i + 1] - w[:, i]
            x = x + s * delta
            xd = xd + ds / d[i] * delta
            xdd = xdd + dds / d[i] ** 2 * delta
        start = edges[-1][-1]
        corr = self.structure.correction
        if corr is not None:
            if c is None:
                raise ParameterError("this model has a path correction: give its coefficients")
            dz, dzd, dzdd = corr.offset(t, start, c)
            zero = ca.SX.zeros(self.task_dim)
            x = x + ca.vertcat(zero, dz)
            xd = xd + ca.vertcat(zero, dzd)
            xdd = xdd + ca.vertcat(zero, dzdd)
        return x, xd, xdd

    def jumps_expr(self, d: ca.SX) -> list[ca.SX]:
        """The interior instants where the reference's acceleration (linear law: velocity) may jump: interior
        waypoints and the time law's knees. Not t = 0 and T: there the other side is the robot at rest
        (`sides_expr`)."""
        edges = self.segment_edges(d)
        return [b for seg in edges for b in seg[1:-1]] + [seg[0] for seg in edges[1:]]

    def sides_expr(self, t: ca.SX, d: ca.SX) -> ca.SX:
        """The second side of the point at t, each up to JUMP_TOL·T (`limits.NO_SIDE`...): ON_JUMP on an interior
        jump (`jumps_expr`, the side before it), AT_START at t = 0 (the robot at rest before the start), AT_END at T
        (at rest after the end), NO_SIDE elsewhere. Outside [0, T] the robot stands still at the start or end pose,
        holding its weight and the load's (gravity, the lever rule for tip-over), so those rest states are limits of
        their own: where the path starts or ends with an acceleration they differ from its 0⁺ and T⁻."""
        total = self.segment_edges(d)[-1][-1]
        tol = JUMP_TOL * total
        on = ca.SX(0)
        for b in self.jumps_expr(d):
            on = ca.logic_or(on, ca.fabs(t - b) <= tol)
        return ca.if_else(ca.fabs(t) <= tol, AT_START, ca.if_else(ca.fabs(t - total) <= tol, AT_END,
                                                                    ca.if_else(on, ON_JUMP, NO_SIDE)))

    @cached_property
    def task_rate(self) -> ca.Function:
        """(t, waypoints, durations[, coefficients]) -> Xdot: the reference's rate alone, for the integrators."""
        n_in = 1 + len(self.task_symbols()[1])
        return self.reference.slice("rate", list(range(n_in)), [1], {})

    @cached_property
    def task_rate_before(self) -> ca.Function:
        """`task_rate` from the left at a jump (side "before"): an RK4 step's last stage, at the step's end."""
        t = ca.SX.sym("t")
        task, names = self.task_symbols()
        return ca.Function("rate_before", [t, *task], [self.reference_expr(t, *task, side="before")[1]],
                           ["t", *names], ["xd"])

    @cached_property
    def reference(self) -> ca.Function:
        """(t, waypoints (nx x segments+1), durations[, coefficients]) -> X, Xdot, Xddot."""
        t = ca.SX.sym("t")
        task, names = self.task_symbols()
        x, xd, xdd = self.reference_expr(t, *task)
        return ca.Function("reference", [t, *task], [x, xd, xdd], ["t", *names], ["x", "xd", "xdd"])

    # ---------------------------------------------------------------- trajectory resolution
    def substeps(self, m: int) -> int:
        """Integrator steps per grid interval on an m-point grid (`substeps`: a step of at most
        T/(STEPS_PER_SEGMENT·segments) on the paper's grid, whose spacing is T/m)."""
        return substeps(m, self.structure.segments)

    def breakpoints_expr(self, d: ca.SX) -> list[ca.SX]:
        """Instants where the reference's acceleration jumps: segment starts, the time law's knees, the path's end;
        and a spline law's and a path correction's knots (their third derivative jumps there)."""
        edges = self.segment_edges(d)
        out: list[ca.SX] = [b for seg in edges for b in seg[:-1]]
        out += [seg[0] + fr * d[i] for i, seg in enumerate(edges) for fr in knot_fractions(self.structure.time_law)]
        start = edges[-1][-1]
        out.append(start)
        if self.structure.correction is not None:
            out += [fr * start for fr in self.structure.correction.knots()]
        return out

    def restart_expr(self, t: ca.SX, dt: ca.SX, dt_prev: ca.SX, history: ca.SX, d: ca.SX) -> ca.SX:
        """1 where the step from t must be a one-step RK4 step instead of `hermite_step`: no history, a step size
        change beyond RESTART_RATIO or a zero step, or a breakpoint b with t − dt_prev ≤ b < t + dt, up to
        WINDOW_MARGIN against rounding (the interpolated rates would straddle an acceleration jump)."""
        ok = ca.logic_and(history > 0, ca.logic_and(dt <= RESTART_RATIO * dt_prev, dt_prev <= RESTART_RATIO * dt))
        ok = ca.logic_and(ok, ca.logic_and(dt > 0, dt_prev > 0))  # a repeated grid time: no step to interpolate
        # t − dt_prev can round to just above the previous step point's own time: widen the window on that side by
        # a margin far above rounding (1e-6 of a step), so that a breakpoint on that point always counts; narrow it
        # on the other, so that a step that ends on a breakpoint stays a two-step step (its data lie on one piece;
        # an RK4 step's last stage would take the next piece's rates there)
        t_prev, t_next = t - dt_prev * (1 + WINDOW_MARGIN), t + dt * (1 - WINDOW_MARGIN)
        for b in self.breakpoints_expr(d):
            ok = ca.logic_and(ok, ca.logic_or(b < t_prev, b >= t_next))
        return ca.logic_not(ok)

    def rates_at(self) -> ca.Function:
        """(q, t, p, waypoints, durations[, coefficients]) -> qdot, qddot along the reference."""
        if "rates_at" not in self._cache:
            t = ca.SX.sym("t")
            task, names = self.task_symbols()
            _, xd, xdd = self.reference_expr(t, *task)
            qdot, qddot = self.rates_expr(xd, xdd)
            self._cache["rates_at"] = ca.Function("rates_at", [self.q, t, self.params.p, *task], [qdot, qddot],
                                                  ["q", "t", "p", *names], ["qdot", "qddot"])
        return self._cache["rates_at"]

    def advance(self, substeps: int) -> ca.Function:
        """One grid interval of the evaluator's integrator: `substeps` steps of `hermite_step`, each replaced by
        an RK4 step where `restart_expr` says so.

        (q, qdot_prev, qddot_prev, dt_prev, history, t0, t1, p, task...) -> (q, qdot, qddot, dt, history) at the
        interval's last step point: the state carried to the next interval (qdot, qddot at that step's start).
        """
        key = ("advance", substeps)
        if key not in self._cache:
            task, names = self.task_symbols()
            p = self.params.p
            fp, gp = ca.SX.sym("qdot_prev", self.nq), ca.SX.sym("qddot_prev", self.nq)
            dtp, hist, t0, t1 = (ca.SX.sym(k) for k in ("dt_prev", "history", "t0", "t1"))
            dt = (t1 - t0) / substeps
            q, f_prev, g_prev, dt_prev, history = self.q, fp, gp, dtp, hist
            for i in range(substeps):
                ti = t0 + i * dt
                f, g = self.rates_at()(q, ti, p, *task)
                hermite = hermite_step(q, f, g, f_prev, g_prev, dt, dt_prev)
                rk4 = self.restart_step(q, ti, dt, *task)
                q = ca.if_else(self.restart_expr(ti, dt, dt_prev, history, task[1]), rk4, hermite)
                f_prev, g_prev, dt_prev, history = f, g, dt, ca.SX(1)
            self._cache[key] = ca.Function(
                "advance", [self.q, fp, gp, dtp, hist, t0, t1, p, *task], [q, f_prev, g_prev, dt_prev, history],
                ["q", "qdot_prev", "qddot_prev", "dt_prev", "history", "t0", "t1", "p", *names],
                ["q_next", "qdot", "qddot", "dt", "history_next"])
        return self._cache[key]

    def qdot_expr(self, xd: ca.SX) -> ca.SX:
        """qdot = J_a⁻¹ [Xdot; 0] (eq 8) as an expression of self.q and the task rate xd."""
        return self.linear_solve(self.ja, ca.vertcat(xd, 0))

    def rk4_step(self, q: ca.SX, ti: ca.SX, dt: ca.SX, task_rate: ca.Function, *args: ca.SX) -> ca.SX:
        """One classical RK4 step of qdot = J_a⁻¹ [Xdot(t); 0] from time ti over dt.

        task_rate(t, *args) gives Xdot at time t, so any reference (straight segments, an optimiser's parameterised
        path) reuses the same step: the evaluator's restarts, `step`, the optimiser's NLP.
        """
        return self.rk4_stages(q, ti, dt, task_rate, *args)[0]

    def restart_step(self, q: ca.SX, ti: ca.SX, dt: ca.SX, *task: ca.SX) -> ca.SX:
        """The evaluator's restart: RK4 from ti over dt along the reference, split in two RK4 steps at the first
        breakpoint strictly inside the step (beyond WINDOW_MARGIN of a step from its ends), so that no stage
        straddles an acceleration (linear law: velocity) jump; each step's last stage takes the rates from the
        left, its first from the right. Without a breakpoint inside, the second step has length 0 and changes
        nothing: one RK4 step, as before.
        """
        end = ti + dt
        lo, hi = ti + dt * WINDOW_MARGIN, ti + dt * (1 - WINDOW_MARGIN)
        cut = end
        for b in self.breakpoints_expr(task[1]):
            cut = ca.if_else(ca.logic_and(ca.logic_and(b > lo, b < hi), b < cut), b, cut)
        split = cut < end
        first = self.rk4_stages(q, ti, ca.if_else(split, cut - ti, dt), self.task_rate, *task,
                                end_rate=self.task_rate_before)[0]
        return self.rk4_stages(first, cut, ca.if_else(split, end - cut, 0), self.task_rate, *task,
                               end_rate=self.task_rate_before)[0]

    def rk4_stages(self, q: ca.SX, ti: ca.SX, dt: ca.SX, task_rate: ca.Function, *args: ca.SX,
                   end_rate: ca.Function | None = None) -> tuple[ca.SX, list[ca.SX]]:
        """`rk4_step`'s result and its four stage derivatives k1..k4 (the optimiser's NLP has them as variables);
        `end_rate`, if given, gives Xdot for the last stage (at ti + dt) instead of task_rate."""
        if "qdot" not in self._cache:
            xd = ca.SX.sym("xd", self.nx)
            self._cache["qdot"] = ca.Function("qdot", [self.q, xd, self.params.p], [self.qdot_expr(xd)])
        f = self._cache["qdot"]
        p = self.params.p
        k1 = f(q, task_rate(ti, *args), p)
        k2 = f(q + dt / 2 * k1, task_rate(ti + dt / 2, *args), p)
        k3 = f(q + dt / 2 * k2, task_rate(ti + dt / 2, *args), p)
        k4 = f(q + dt * k3, (end_rate or task_rate)(ti + dt, *args), p)
        return q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), [k1, k2, k3, k4]

    def step(self, substeps: int, *, stages: bool = False) -> ca.Function:
        """(q, t0, t1, p, waypoints, durations[, coefficients]) -> q at t1 along the reference, by `substeps` RK4
        steps; with `stages`, also their stage derivatives (nq x 4·substeps: k1..k4 of each step in turn)."""
        key = ("step", substeps, stages)
        if key not in self._cache:
            task, names = self.task_symbols()
            t0, t1 = ca.SX.sym("t0"), ca.SX.sym("t1")
            rate = self.task_rate
            dt = (t1 - t0) / substeps
            q, ks = self.q, []
            for i in range(substeps):
                q, k = self.rk4_stages(q, t0 + i * dt, dt, rate, *task)
                ks += k
            outs, out_names = ([q, ca.horzcat(*ks)], ["q_next", "stages"]) if stages else ([q], ["q_next"])
            self._cache[key] = ca.Function("step", [self.q, t0, t1, self.params.p, *task], outs,
                                           ["q", "t0", "t1", "p", *names], out_names)
        return self._cache[key]

    # ---------------------------------------------------------------- per grid point
    def _point(self, other: bool, name: str) -> ca.Function:
        """Everything at one grid point from q and t: rates, det J_a, residual, both Newton–Euler passes, speeds,
        the limits' load intervals per column (`limits.LimitSet.intervals`), with a support the balance, and
        `side`, per column the side code (`limits.SIDE_CODES`) the intervals would report.

        The point itself (`other` False) takes the reference's side "after" and outputs its flag `jump`
        (`sides_expr`) and side AFTER where that is ON_JUMP (else 0: the point itself). Its other side (`other`)
        takes the side "before" at an interior jump (side BEFORE), and at t = 0 and T the robot at rest in the
        same pose: X itself, every rate zero (side REST_BEFORE, REST_AFTER)."""
        t = ca.SX.sym("t")
        task, names = self.task_symbols()
        trial = ca.SX.sym("trial_load")
        x, xd, xdd = self.reference_expr(t, *task, side="before" if other else "after")
        qdot, qddot = self.rates_expr(xd, xdd)
        flag = self.sides_expr(t, task[1])
        ncol = len(self.limits.columns)
        if other:  # at rest: zero rates whatever J_a is (a singular end pose gives 0/0 through J_a⁻¹)
            rest = flag >= AT_START
            qdot, qddot = (ca.if_else(rest, ca.SX.zeros(self.nq), v) for v in (qdot, qddot))
            side = ca.if_else(flag == AT_START, REST_BEFORE, ca.if_else(flag == AT_END, REST_AFTER, BEFORE))
        else:
            side = ca.if_else(flag == ON_JUMP, AFTER, 0)
        residual = ca.norm_inf(self.h - x)
        state = self.state_expr(qdot, qddot, trial)
        c_lo, c_hi, code = self.limits.intervals(state)
        outs = dict(qdot=qdot, qddot=qddot, det=self.det, det_ratio=self.det_ratio, residual=residual,
                    tau_nl=state.tau_nl, tau_l=state.tau_l, lateral_nl=state.lateral_nl, lateral_l=state.lateral_l,
                    speeds=state.speeds, tip=self.geo.tip, c_lo=c_lo, c_hi=c_hi, code=code,
                    **self.balance_outputs(state), jump=flag, side=ca.repmat(side, ncol, 1))
        if other:
            del outs["jump"]
        return ca.Function(name, [self.q, t, self.params.p, *task, trial, *self.limit_symbols()],
                           list(outs.values()), ["q", "t", "p", *names, "trial_load", *self.limit_names],
                           list(outs.keys()))

    @cached_property
    def point(self) -> ca.Function:
        """`_point` on the reference's side "after" (the evaluator's own convention), with `jump`, the point's
        second side (`sides_expr`), and `side`."""
        return self._point(False, "point")

    @cached_property
    def point_other(self) -> ca.Function:
        """`point`'s other side: the limits from the left at an interior jump, the robot at rest at t = 0 and T;
        evaluated only where `point` flags one (and at the rest after the end when T is not on the grid), its load
        intervals intersected with `point`'s (`limits.intersect_function`)."""
        return self._point(True, "point_other")

    def tail_expr(self, t_last: ca.SX | ca.MX, d: ca.SX | ca.MX) -> tuple[ca.SX | ca.MX, ca.SX | ca.MX]:
        """(T, 1 where the grid's last instant t_last lies before T beyond JUMP_TOL·T): there the rest after the end
        is in the end pose q(T), integrated from the last point by one more interval of that grid's steps (on a
        task's grid t_k = (k − 1)·T/m, one interval like every other). On T itself the point has the rest as its
        other side (`sides_expr`); past T it stands still itself."""
        total = self.segment_edges(d)[-1][-1]
        return total, t_last < total - JUMP_TOL * total

    @property
    def trajectory_inputs(self) -> list[str]:
        """The whole-trajectory inputs in order: q0, t, p, waypoints, durations, trial_load, stall, no_load, then
        the optional ones: coefficients (a path correction), law (a spline time law), support (`limit_names`)."""
        names = self.task_symbols()[1]
        limits, lead = self.limit_names, len(LEADING_INPUTS)
        return ["q0", "t", "p", *names[:2], "trial_load", *limits[:lead], *names[2:], *limits[lead:]]

    def trajectory(self, m: int) -> ca.Function:
        """The whole per-trajectory evaluation on an m-point grid, one call.

        Inputs: `trajectory_inputs`. Outputs: q and `point`'s outputs, one column per grid point.
        """
        key = ("trajectory", m)
        if key in self._cache:
            return self._cache[key]
        if m < 1:
            raise ParameterError("grid: the trajectory needs at least one grid point")
        sizes = {"q0": (self.nq, 1), "t": (1, m), "p": (self.params.p.numel(), 1), "trial_load": (1, 1)}
        task, task_names = self.task_symbols()
        sizes.update({k: v.shape for k, v in zip(task_names, task, strict=True)})
        sizes.update({k: v.shape for k, v in zip(self.limit_names, self.limit_symbols(), strict=True)})
        ins = {k: ca.MX.sym(k, *sizes[k]) for k in self.trajectory_inputs}
        q0, tg, p = ins["q0"], ins["t"], ins["p"]
        ref = [ins[k] for k in task_names]
        zero = ca.MX.zeros(self.nq)
        carry: list[ca.MX] = [q0, zero, zero, ca.MX(0), ca.MX(0)]  # C's state before the first step
        if m > 1:
            step = self.advance(self.substeps(m)).mapaccum("integrate", m - 1, 5)
            dt0 = (tg[0, 1] - tg[0, 0]) / self.substeps(m)  # any finite value: history 0 forces an RK4 start
            acc = step(q0, zero, zero, dt0, 0, tg[:, :-1], tg[:, 1:], p, *ref)
            qgrid = ca.horzcat(q0, acc[0])
            carry = [a[:, -1] for a in acc]
        else:
            qgrid = q0
        args = [ins["trial_load"], *[ins[k] for k in self.limit_names]]
        pt = dict(zip(self.point.name_out(), self.point.map(m)(qgrid, tg, p, *ref, *args), strict=True))
        # the reference model evaluates the other side everywhere and keeps it where `jump` says (the kernels
        # evaluate it only there: the same values)
        po = dict(zip(self.point_other.name_out(), self.point_other.map(m)(qgrid, tg, p, *ref, *args),
                      strict=True))
        nc = len(self.limits.columns)
        select = jump_select_function(nc, self.limits.empty_codes)
        lims = ("c_lo", "c_hi", "code", "side")
        pt.update(zip(lims, select.map(m)(pt["jump"], *[pt[k] for k in lims], *[po[k] for k in lims]), strict=True))
        # the rest after the end where the grid stops short of T: the end pose q(T) by one more interval of the
        # same steps from the last point (`tail_expr`), its rest intersected into the last point's limits
        total, tail = self.tail_expr(tg[0, m - 1], ins["durations"])
        q_end = self.advance(self.substeps(m))(*carry, tg[0, m - 1], total, p, *ref)[0]
        end = dict(zip(self.point_other.name_out(), self.point_other(q_end, total, p, *ref, *args), strict=True))
        last = select(tail, *[pt[k][:, m - 1] for k in lims], *[end[k] for k in lims])
        pt.update({k: ca.horzcat(pt[k][:, :m - 1], v) for k, v in zip(lims, last, strict=True)})
        outs = {"q": qgrid, **pt}
        fn = ca.Function(f"trajectory_{m}", list(ins.values()), list(outs.values()), list(ins.keys()),
                         list(outs.keys()))
        self._cache[key] = fn
        return fn
