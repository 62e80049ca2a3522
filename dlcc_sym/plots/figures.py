"""Figures of one evaluated case: the paper's Figs 3–8 and the joint torques at capacity.

`case_figures(result, outdir)` writes four PNGs:

- ``{name}_motion.png``: the end-effector path, the path of F (and G) and snapshots of the robot (Figs 3/6);
- ``{name}_allowable_load.png``: the allowable load per joint along the trajectory, its minimum, m_load (Figs 4/7);
- ``{name}_joints.png``: base heading and arm joint angles and rates, and the mount point F (Figs 5/8);
- ``{name}_torques.png``: each joint's torque at capacity, tau_nl + m_load·tau_l, inside its motor band.

`case_jobs` gives them as `workers.FigureJob`s, which `workers.draw` writes in worker processes where there are
cores to spare; the motion figure and a URDF arm's side view are `motion`'s, what every figure shares is `style`'s.

matplotlib is imported inside the functions (importing dlcc_sym stays fast) and used through its object-oriented
API with the Agg canvas, so no global backend is switched and no pyplot state is touched.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..pipeline.capacity import NONFINITE, NOT_FOLLOWED, OK, OVERSPEED, REASONS
from ..pipeline.evaluate import Result
from .motion import motion_figure, side_figure
from .style import (
    GUARANTEED_COLOR,
    LIMIT_COLOR,
    UNREALIZABLE_COLOR,
    ZMP_COLOR,
    bad_points,
    fmt_kg,
    grid_step,
    joint_colors,
    joint_label,
    k_axis,
    mark_limit_time,
    new_figure,
    shade_bad,
    suptitle,
    theta_label,
    time_limits,
    time_span,
)
from .workers import FigureJob, draw

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..pipeline.guaranteed import Guaranteed

ALLOWABLE_CLIP = 5.0
"""The allowable-load plot's y-axis ends at this multiple of m_load (the load is unbounded where tau_l ≈ 0)."""


def case_jobs(result: Result, outdir: Path, robust: Guaranteed | None = None) -> list[FigureJob]:
    """The figures of `result` in `outdir`: motion (the top view), a URDF arm's side view, allowable load (with
    `robust`, its guaranteed band), joints, torques."""
    makers = (("motion", motion_figure), ("allowable_load", allowable_load_figure), ("joints", joints_figure),
              ("torques", torques_figure))
    if result.robot.urdf is not None:  # a spatial arm: the top view above, and the side view
        makers = (*makers[:1], ("side", side_figure), *makers[1:])
    result.positions  # noqa: B018 (computed here, in the caller: a worker must not build CasADi Functions)
    return [FigureJob(make, (result, robust) if suffix == "allowable_load" and robust is not None else (result,),
                      Path(outdir) / f"{result.name}_{suffix}.png") for suffix, make in makers]


def case_figures(result: Result, outdir: Path, robust: Guaranteed | None = None) -> list[Path]:
    """Write the figures of `result` into `outdir` (created if missing) and return their paths: motion (the top
    view), allowable load (with `robust`, its guaranteed band), joints, torques; a URDF arm's side view too."""
    return draw(case_jobs(result, outdir, robust))


# ---------------------------------------------------------------------------------------------------- 2. allowable
def _allowable_top(result: Result) -> float:
    """A sensible y-axis top for the allowable load: a few times m_load, or the curve's own range if smaller."""
    cap = result.capacity
    cols = cap.counted if cap.counted.any() else np.ones_like(cap.counted)
    vals = cap.allowable[:, cols]
    low = vals.min(axis=1)
    fin = low[np.isfinite(low) & (low > 0)]
    if math.isfinite(cap.m_load) and cap.m_load > 0:
        top = ALLOWABLE_CLIP * cap.m_load
        if fin.size:
            top = min(top, 1.08 * float(fin.max()))
        return max(top, 1.25 * cap.m_load)
    if fin.size:
        return 1.5 * float(np.percentile(fin, 50))
    pos = vals[np.isfinite(vals) & (vals > 0)]
    return 1.5 * float(np.percentile(pos, 50)) if pos.size else 1.0


def _path_lines(ax: Axes, axl: Axes, result: Result, colors: list) -> None:
    """Each whole-path limit's largest load per column (the continuous torque's per motor): one horizontal line
    over the whole motion (no point decides it), in its column's colour, dash-dotted."""
    names = result.capacity.columns
    for p in result.capacity.paths:
        for j, hi, text, counted in p.figure_lines():
            label = f"{joint_label(names[j])}: {text}"
            style = {"lw": 1.6, "ls": "-."} if counted else {"lw": 1.0, "ls": ":", "alpha": 0.7}
            ax.axhline(hi, color=colors[j], zorder=2, label=label if counted else f"{label} (not counted)", **style)
            if hi > 0:
                axl.axhline(hi, color=colors[j], zorder=2, **style)


def allowable_load_figure(result: Result, robust: Guaranteed | None = None) -> Figure:
    """Allowable load per joint along the trajectory, its per-point minimum and m_load (paper Figs 4/7); with
    `robust` (the guaranteed load over tolerances), the guaranteed band: between the nominal minimum and the
    per-point minimum every robot of the box admits, and the guaranteed load with its deciding point.

    Top panel: linear, clipped a few times above m_load. Bottom panel: log scale over the whole range; points where
    a joint's load torque vanishes (allowable load unbounded) are marked by triangles at the top edge.
    """
    cap, mot = result.capacity, result.motion
    t = mot.t
    names = result.robot.joint_names()
    bad = bad_points(result)
    top = _allowable_top(result)
    lim = cap.limiting
    any_counted = bool(cap.counted.any())
    finite_load = math.isfinite(cap.m_load)
    colors = joint_colors(len(names))

    fig = new_figure(9.0, 7.2)
    ax, axl = fig.subplots(2, 1, sharex=True, height_ratios=[2.2, 1.0])
    pos = cap.allowable[np.isfinite(cap.allowable) & (cap.allowable > 0)]
    log_lo = min(float(pos.min()) if pos.size else top, cap.m_load if finite_load and cap.m_load > 0 else top)
    log_hi = min(max(float(pos.max()) if pos.size else top, 10 * log_lo) * 3, 1e4 * top)
    far = 1e3 * max(top, log_hi)  # stand-in for inf/huge values: the lines leave the plot at the top

    def series(y: np.ndarray) -> np.ndarray:
        return np.minimum(np.where(np.isnan(y), far, y), far)

    if any_counted:  # the envelope first, underneath the joint lines
        low = series(cap.allowable_min)
        ax.plot(t, low, color="0.15", lw=6.0, alpha=0.22, solid_capstyle="round", zorder=1,
                label="allowable load (min over everything counted)")
        axl.plot(t, np.where(low > 0, low, np.nan), color="0.15", lw=5.0, alpha=0.22, zorder=1)
    for j, name in enumerate(names):
        y = series(cap.allowable[:, j])
        style = ({"marker": "o", "ms": 2.8, "lw": 1.4, "label": joint_label(name)} if cap.counted[j] else
                 {"lw": 1.0, "ls": "--", "alpha": 0.6, "label": f"{joint_label(name)} (not counted)"})
        ax.plot(t, y, color=colors[j], zorder=3, **style)
        style.pop("label")
        style.pop("marker", None)
        axl.plot(t, np.where(y > 0, y, np.nan), color=colors[j], zorder=3, **style)
    for kind, label, color in (("tipover", "tip-over (min over the support edges)", ZMP_COLOR),
                               ("traction", "traction (min over the drive wheels)", "#b15928")):
        if kind not in cap.kinds:
            continue
        counted = bool(cap.counted[[k == kind for k in cap.kinds]].any())
        y = series(cap.allowable_of(kind))
        style = {"lw": 2.0, "label": label} if counted else {"lw": 1.2, "ls": "--", "alpha": 0.7,
                                                            "label": f"{label} (not counted)"}
        ax.plot(t, y, color=color, zorder=3, **style)
        style.pop("label")
        axl.plot(t, np.where(y > 0, y, np.nan), color=color, zorder=3, **style)
    _path_lines(ax, axl, result, colors)
    cols = cap.counted if any_counted else np.ones_like(cap.counted)
    motors = cols & (np.asarray(cap.kinds or ("motor",) * cols.size) == "motor")  # the support's drawn above
    off = np.any(cap.allowable[:, motors] > log_hi, axis=1)
    if off.any():
        axl.plot(t[off], np.full(off.sum(), log_hi), "^", color="0.25", ms=6, clip_on=False, zorder=5,
                 label="a counted joint's load is unbounded (load torque ≈ 0) or off scale")

    if finite_load:
        ax.axhline(cap.m_load, color=LIMIT_COLOR, ls="--", lw=1.1, zorder=2)
        if cap.m_load > 0:
            axl.axhline(cap.m_load, color=LIMIT_COLOR, ls="--", lw=1.0, zorder=2)
    if lim is not None and finite_load:
        ax.plot(lim.t, cap.m_load, "*", ms=16, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=6,
                label=f"m_load = {fmt_kg(cap.m_load)}", clip_on=False)
        x0, x1 = time_span(result)  # place the box by the axis, which a one-point grid widens to [0, T]
        span = x1 - x0
        right = lim.t > x0 + 0.6 * span
        x_text = lim.t - 0.06 * span if right else lim.t + 0.06 * span
        y_text = cap.m_load + 0.3 * top if cap.m_load < 0.55 * top else cap.m_load - 0.3 * top
        head = f"m_load = {fmt_kg(cap.m_load)}" if cap.realizable else "unrealizable: m_load = 0, first at"
        ax.annotate(f"{head}\n{joint_label(lim.joint_name)}, k = {lim.k}, "
                    f"t = {lim.t:.3g} s\nend effector ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) m",
                    (lim.t, cap.m_load), xytext=(x_text, y_text), fontsize=9, ha="right" if right else "left",
                    va="center", color=LIMIT_COLOR,
                    bbox={"boxstyle": "round,pad=0.3", "fc": "white", "ec": LIMIT_COLOR, "alpha": 0.9},
                    arrowprops={"arrowstyle": "->", "color": LIMIT_COLOR, "lw": 0.9}, zorder=7)
        if cap.m_load > 0:
            axl.plot(lim.t, cap.m_load, "*", ms=12, color=LIMIT_COLOR, mec="black", mew=0.5, zorder=6,
                     clip_on=False)
    if robust is not None:
        _guaranteed_band(ax, axl, result, robust, series)
    if cap.c_min > 0 and math.isfinite(cap.c_min):
        m_min = cap.c_min * cap.trial_load
        ax.axhline(m_min, color="0.3", ls="-.", lw=1.0, label=f"least load needed = {m_min:.3g} kg")

    if bad.any():
        shade_bad(ax, t, bad, grid_step(result), label=True)
        shade_bad(axl, t, bad, grid_step(result))
        cols = np.flatnonzero(cap.counted) if any_counted else np.arange(len(names))
        kk, jj = np.nonzero(cap.code[:, cols] != OK)
        ax.plot(t[kk], np.zeros(kk.size), "x", color=UNREALIZABLE_COLOR, ms=7, mew=1.5, zorder=6, clip_on=False,
                label="unrealizable (allowable load 0)")
        reasons = sorted({int(c) for c in cap.code[:, cols][kk, jj]})
        # the counted columns' reasons as the capacity words them (a joint's range: which, by how much)
        texts = list(dict.fromkeys(r for _, _, r in cap.unrealizable)) if any_counted else [REASONS[c] for c in reasons]
        ax.text(0.01, 0.98, "unrealizable: " + ";\n".join(texts), transform=ax.transAxes,
                va="top", fontsize=8, color=UNREALIZABLE_COLOR, bbox={"fc": "white", "ec": "none", "alpha": 0.85},
                zorder=8)

    ax.set_ylim(0, top)
    ax.set_ylabel(f"allowable load [kg]\n(axis clipped at {top:.4g} kg)")
    ax.legend(loc="best", framealpha=0.9, ncols=2 if len(names) > 4 else 1)
    time_limits(ax, result)
    k_axis(ax, t)
    mark_limit_time(ax, result)

    axl.set_yscale("log")
    axl.set_ylim(log_lo / 2, log_hi)
    axl.set_ylabel("allowable load [kg]\n(log scale)")
    axl.set_xlabel("time t [s]")
    if off.any():
        axl.legend(loc="upper left", framealpha=0.9, fontsize=8)
    mark_limit_time(axl, result)
    suptitle(fig, result, "allowable load along the trajectory")
    return fig


def _guaranteed_band(ax: Axes, axl: Axes, result: Result, robust: Guaranteed, series: Callable) -> None:
    """The guaranteed band on both panels: from the nominal per-point minimum down to the guaranteed one, and the
    guaranteed load's line and star."""
    t, low = result.motion.t, series(result.capacity.allowable_min)
    g_low = series(robust.capacity.allowable_min)
    for axis in (ax, axl):
        axis.fill_between(t, np.minimum(g_low, low), low, color=GUARANTEED_COLOR, alpha=0.28, lw=0, zorder=2,
                          step=None, label="guaranteed band (nominal to every robot of the box)" if axis is ax
                          else None)
        axis.plot(t, np.where(g_low > 0, g_low, np.nan), color=GUARANTEED_COLOR, lw=1.3, zorder=4)
    m = robust.m_load
    if math.isfinite(m):
        ax.axhline(m, color=GUARANTEED_COLOR, ls=":", lw=1.3, zorder=2)
        if m > 0:
            axl.axhline(m, color=GUARANTEED_COLOR, ls=":", lw=1.2, zorder=2)
        lim = robust.limiting
        if lim is not None:
            ax.plot(lim.t, m, "*", ms=13, color=GUARANTEED_COLOR, mec="black", mew=0.6, zorder=6, clip_on=False,
                    label=f"guaranteed = {fmt_kg(m)} ({joint_label(lim.joint_name)}, k = {lim.k})")


# ---------------------------------------------------------------------------------------------------- 3. joints
def joints_figure(result: Result) -> Figure:
    """Base heading, arm joint angles and their rates; the mount point F (paper Figs 5/8)."""
    mot = result.motion
    t = mot.t
    n = result.robot.n
    bad = bad_points(result)
    ok = ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))  # where the motion itself is meaningful
    q = np.where(ok[:, None], mot.q, np.nan)
    qd = np.where(ok[:, None], mot.qdot, np.nan)

    fig = new_figure(11.0, 7.6)
    gs = fig.add_gridspec(2, 2, height_ratios=[2.0, 1.0])
    a_ang = fig.add_subplot(gs[0, 0])
    a_rate = fig.add_subplot(gs[0, 1], sharex=a_ang)
    a_pos = fig.add_subplot(gs[1, 0], sharex=a_ang)
    a_vel = fig.add_subplot(gs[1, 1], sharex=a_ang)
    labels = [r"$\theta_0$ (base heading)"] + [theta_label(i) for i in range(1, n + 1)]
    colors = joint_colors(n + 2)
    for i, label in enumerate(labels):
        style = {"color": "0.2", "ls": "-", "lw": 2.0} if i == 0 else {"color": colors[i - 1]}
        a_ang.plot(t, np.degrees(q[:, 2 + i]), marker=".", ms=3.5, label=label, **style)
        rate_label = theta_label(i, rate=True)
        a_rate.plot(t, np.degrees(qd[:, 2 + i]), marker=".", ms=3.5, label=rate_label, **style)
    a_ang.set_ylabel("angle [deg]")
    a_ang.set_title("base heading and relative arm joint angles")
    a_rate.set_ylabel("rate [deg/s]")
    a_rate.set_title("angular rates")

    # the arm motors' no-load speeds, when the rates come near them
    wnl = np.array([mtr.no_load_speed for mtr in result.robot.arm_motors])
    peak = np.nanmax(np.abs(mot.qdot[ok][:, 3:])) if ok.any() else 0.0
    if peak > 0.5 * wnl.min():
        for i, w in enumerate(sorted(set(wnl.tolist()))):
            for sgn in (1, -1):
                a_rate.axhline(sgn * math.degrees(w), color="0.4", ls=":", lw=1.2,
                               label=f"arm motor no-load speed ±{math.degrees(w):.0f} deg/s"
                               if sgn > 0 and i == 0 else None)
        over = np.any(result.capacity.code == OVERSPEED, axis=1)
        if over.any():
            a_rate.plot(t[over], np.zeros(over.sum()), "x", color=UNREALIZABLE_COLOR, ms=6, label="overspeed")

    for i, (label, rate) in enumerate(((r"$x_f$", r"$\dot x_f$"), (r"$y_f$", r"$\dot y_f$"))):
        color = ("#8c564b", "#e377c2")[i]
        a_pos.plot(t, q[:, i], color=color, marker=".", ms=3, label=label)
        a_vel.plot(t, qd[:, i], color=color, marker=".", ms=3, label=rate)
    a_pos.set_ylabel("F position [m]")
    a_pos.set_title("arm mount F", fontsize=9.5)
    a_vel.set_ylabel("F velocity [m/s]")
    a_vel.set_title("velocity of F", fontsize=9.5)

    for ax in (a_ang, a_rate, a_pos, a_vel):
        if bad.any():
            shade_bad(ax, t, bad, grid_step(result), label=ax is a_ang)
        mark_limit_time(ax, result)
        time_limits(ax, result)
        ax.legend(loc="best", framealpha=0.9, ncols=2 if ax in (a_ang, a_rate) and n > 2 else 1)
    for ax in (a_pos, a_vel):
        ax.set_xlabel("time t [s]")
    lim = result.capacity.limiting
    extra = f" (dotted red line: limiting point t = {lim.t:.3g} s)" if lim is not None else ""
    suptitle(fig, result, "joint angles and rates" + extra)
    return fig


# ---------------------------------------------------------------------------------------------------- 4. torques
def torques_figure(result: Result) -> Figure:
    """Each joint's torque at capacity, tau_nl + m_load·tau_l, inside its motor band [T−, T+] at that speed."""
    from matplotlib.lines import Line2D

    cap, tor, mot = result.capacity, result.torques, result.motion
    t = mot.t
    names = result.robot.joint_names()
    nj = len(names)
    colors = joint_colors(nj)
    bad = bad_points(result)
    lim = cap.limiting
    load = cap.m_load if math.isfinite(cap.m_load) else 0.0
    # where the motion has left the task its torques mean nothing: leave them out (the shading shows those points)
    ok = ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))[:, None]
    tau_nl = np.where(ok, tor.tau_nl, np.nan)
    tau = np.where(ok, tor.tau_nl + load * tor.tau_l, np.nan)
    lower = np.where(ok, tor.lower, np.nan)
    upper = np.where(ok, tor.upper, np.nan)

    ncols = 2 if nj <= 4 else 3
    nrows = math.ceil(nj / ncols)
    fig = new_figure(5.0 * ncols, 3.1 * nrows + 1.0)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for j, name in enumerate(names):
        ax = axes[j]
        counted = bool(cap.counted[j])
        color = colors[j]
        ax.fill_between(t, lower[:, j], upper[:, j], color="0.5", alpha=0.12, lw=0,
                        label="motor band T−…T+ at the joint speed")
        ax.plot(t, upper[:, j], color="0.35", lw=1.0, label="T+ / T−")
        ax.plot(t, lower[:, j], color="0.35", lw=1.0)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.plot(t, tau_nl[:, j], color=color, lw=1.0, ls="--", alpha=0.8, label="without load, tau_nl")
        ax.plot(t, tau[:, j], color=color, lw=2.0, marker=".", ms=3.5,
                label=f"at capacity, tau_nl + {load:.4g} kg·tau_l" if load > 0 else "at capacity (m_load = 0)")
        with np.errstate(invalid="ignore"):
            margin = np.minimum(upper[:, j] - tau[:, j], tau[:, j] - lower[:, j])
        if np.isfinite(margin).any():
            k = int(np.nanargmin(margin))
            ax.text(0.02, 0.04, f"least margin {margin[k]:.3g} N·m at k = {k + 1}", transform=ax.transAxes,
                    fontsize=8, color="0.25", bbox={"fc": "white", "ec": "none", "alpha": 0.75})
        if lim is not None and lim.column == j and math.isfinite(cap.m_load):
            what = "limiting point" if cap.realizable else "first unrealizable point"
            ax.plot(lim.t, tau[lim.row, j], "*", ms=15, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=6,
                    label=f"{what} (k = {lim.k})")
        if bad.any():
            shade_bad(ax, t, bad, grid_step(result), label=True)
            badj = (cap.code[:, j] != OK) & ok[:, 0]
            ax.plot(t[badj], tau[badj, j], "x", color=UNREALIZABLE_COLOR, ms=6, mew=1.4, zorder=5,
                    label="unrealizable here")
        mark_limit_time(ax, result)
        kind = "" if counted else " (not counted)"
        ax.set_title(joint_label(name) + kind, color="black" if counted else "0.4")
        ax.set_ylabel("torque [N·m]")
        time_limits(ax, result)
        if j >= nj - ncols:  # the lowest panel of its column
            ax.set_xlabel("time t [s]")
            ax.tick_params(labelbottom=True)
    # one legend for all panels, in a spare panel if there is one
    handles, labels = {}, {}
    for ax in axes[:nj]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            key = lab.split(" (k =")[0]
            if key not in handles:
                handles[key], labels[key] = h, lab
    for key, h in handles.items():  # the joint lines differ only in colour: show them in neutral grey
        if key.startswith(("without load", "at capacity")):
            handles[key] = Line2D([], [], color="0.25", ls=h.get_linestyle(), lw=h.get_linewidth(),
                                  marker=h.get_marker(), ms=h.get_markersize())
    if nj < axes.size:
        for ax in axes[nj:]:
            ax.set_axis_off()
        axes[nj].legend(list(handles.values()), list(labels.values()), loc="center", framealpha=0.9)
    else:
        fig.legend(list(handles.values()), list(labels.values()), loc="outside lower center",
                   ncols=min(4, len(handles)), framealpha=0.9)
    note = "" if math.isfinite(cap.m_load) else " (no counted joints: torques without load)"
    suptitle(fig, result, "joint torques at capacity" + note)
    return fig
