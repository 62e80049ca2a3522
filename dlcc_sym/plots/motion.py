"""The top view of the motion (paper Figs 3/6: the end-effector path, the paths of F and G, snapshots of the robot,
the zero-moment point) and a URDF arm's side view."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..pipeline.capacity import NONFINITE, NOT_FOLLOWED
from ..pipeline.evaluate import Positions, Result
from .style import LIMIT_COLOR, UNREALIZABLE_COLOR, ZMP_COLOR, bad_points, joint_label, keep_apart, new_figure, suptitle

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

SNAPSHOTS = 7
"""Robot snapshots drawn in the motion figure (plus the limiting configuration)."""


def base_outline(result: Result) -> dict[str, np.ndarray]:
    """The base drawn in its own frame (x forward from G along the heading, y to the left), metres."""
    b = result.robot.base
    r, w = b.wheel_radius, b.half_track
    tw = max(0.25 * r, 0.03 * w)  # wheel tyre width as drawn
    half = max(w - tw, 0.5 * w)  # body half-width, inside the wheels
    rear = max(1.4 * r, 0.3 * b.l0)
    front = b.l0 + max(0.25 * b.l0, 0.5 * r)
    body = np.array([[-rear, -half], [front, -half], [front, half], [-rear, half], [-rear, -half]])
    wheel = np.array([[-r, -tw / 2], [r, -tw / 2], [r, tw / 2], [-r, tw / 2], [-r, -tw / 2]])
    out = {
        "body": body,
        "wheel_right": wheel + [0.0, -w],
        "wheel_left": wheel + [0.0, w],
        "axle": np.array([[0.0, -w], [0.0, w]]),
    }
    sup = result.robot.support
    if sup is not None:  # the support polygon, closed, counter-clockwise
        corners = [e.a for e in sup.edges]
        out["support"] = np.array([*corners, corners[0]])
    return out


def _place(points: np.ndarray, centre: np.ndarray, heading: float) -> np.ndarray:
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s], [s, c]])
    return points @ rot.T + centre


def _draw_robot(ax: Axes, outline: dict[str, np.ndarray], joints: np.ndarray, centre: np.ndarray, heading: float,
                color: Any, *, lw: float = 1.4, alpha: float = 1.0, zorder: float = 2.0, fill: float = 0.06) -> None:
    body = _place(outline["body"], centre, heading)
    ax.fill(body[:, 0], body[:, 1], color=color, alpha=fill * alpha, lw=0, zorder=zorder)
    ax.plot(body[:, 0], body[:, 1], color=color, lw=0.9 * lw, alpha=0.8 * alpha, zorder=zorder)
    for side in ("wheel_right", "wheel_left"):
        wheel = _place(outline[side], centre, heading)
        ax.fill(wheel[:, 0], wheel[:, 1], color=color, alpha=0.85 * alpha, lw=0, zorder=zorder + 0.1)
    if "support" in outline:
        poly = _place(outline["support"], centre, heading)
        ax.plot(poly[:, 0], poly[:, 1], color=color, lw=0.8 * lw, ls=":", alpha=0.9 * alpha, zorder=zorder)
    axle = _place(outline["axle"], centre, heading)
    ax.plot(axle[:, 0], axle[:, 1], color=color, lw=0.7 * lw, ls="--", alpha=0.7 * alpha, zorder=zorder)
    ax.plot(*centre, marker="+", ms=6, color=color, alpha=alpha, zorder=zorder + 0.2)
    ax.plot(joints[:, 0], joints[:, 1], color=color, lw=2.0 * lw, alpha=alpha, solid_capstyle="round",
            zorder=zorder + 0.3)
    ax.plot(joints[:-1, 0], joints[:-1, 1], "o", ms=4.5, mfc="white", mec=color, mew=1.2, alpha=alpha,
            zorder=zorder + 0.4)
    ax.plot(joints[-1, 0], joints[-1, 1], "s", ms=3.5, color=color, alpha=alpha, zorder=zorder + 0.4)


def _snapshot_indices(pos: Positions, drawable: np.ndarray, limit_k: int | None) -> list[int]:
    """About SNAPSHOTS grid points spread evenly along the path travelled (tip and F), first and last included.

    Spacing by distance rather than time keeps snapshots apart where a smooth time law starts and ends slowly.
    An interior snapshot that would sit on the limiting configuration (drawn separately) is dropped.
    """
    good = np.flatnonzero(drawable)
    if good.size == 0:
        return []
    tip = pos.joints[good, -1, :]
    mount = pos.mount[good]
    step = np.linalg.norm(np.diff(tip, axis=0), axis=1) + np.linalg.norm(np.diff(mount, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if s[-1] <= 0:
        picks = [0]
    else:
        targets = np.linspace(0.0, s[-1], min(SNAPSHOTS, good.size))
        picks = sorted({int(np.argmin(np.abs(s - x))) for x in targets})
    ks = [int(good[i]) for i in picks]
    if limit_k is not None and ks:
        sl = s[np.searchsorted(good, limit_k)] if limit_k in good else None
        gap = 0.3 * s[-1] / max(SNAPSHOTS - 1, 1)
        ks = [k for k, i in zip(ks, picks, strict=True)
              if sl is None or abs(s[i] - sl) > gap or k in (ks[0], ks[-1])]
    return ks


def motion_figure(result: Result) -> Figure:
    """Snapshots of the robot with the end-effector path and the path of F (paper Figs 3/6)."""
    import matplotlib as mpl

    pos = result.positions
    mot = result.motion
    t = mot.t
    m = t.size
    tip = pos.joints[:, -1, :]
    finite = np.all(np.isfinite(pos.joints.reshape(m, -1)), axis=1) & np.isfinite(pos.theta0)
    drawable = finite & ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))
    bad = bad_points(result)
    outline = base_outline(result)

    fig = new_figure(10.0, 7.4)
    ax = fig.add_subplot()
    cmap = mpl.colormaps["viridis"]
    norm = mpl.colors.Normalize(vmin=float(t[0]), vmax=float(t[-1]) if m > 1 else float(t[0]) + result.task.duration)

    lim = result.capacity.limiting
    show_limit = lim is not None and math.isfinite(result.capacity.m_load) and bool(drawable[lim.row])
    labels = []
    for k in _snapshot_indices(pos, drawable, lim.row if show_limit and lim is not None else None):
        _draw_robot(ax, outline, pos.joints[k], pos.centre[k], pos.theta0[k], cmap(norm(t[k]) * 0.9),
                    alpha=0.85, zorder=2)
        labels.append(ax.annotate(f"t = {t[k]:.3g} s", pos.joints[k, -1], xytext=(5, -12),
                                  textcoords="offset points", fontsize=7.5, color=cmap(norm(t[k]) * 0.9), zorder=6,
                                  bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7}))
    # the snapshots' colours are their times (the colour bar); the legend says what is drawn in them
    snapshots = [mpl.patches.Patch(fc=cmap(0.45), ec=cmap(0.45), alpha=0.85,
                                   label="snapshots: base, wheels (bars), arm")]

    # the desired straight task path through the waypoints, then the realised paths
    if result.redundancy is not None:  # a joint trajectory commands no end-effector path
        wp = np.asarray(result.task.waypoints, dtype=float)
        ax.plot(wp[:, 0], wp[:, 1], color="0.55", lw=1.0, ls=(0, (4, 3)), zorder=3,
                label="commanded end-effector path")
    f = np.where(drawable[:, None], pos.mount, np.nan)
    g = np.where(drawable[:, None], pos.centre, np.nan)
    e = np.where(drawable[:, None], tip, np.nan)
    ax.plot(g[:, 0], g[:, 1], color="#8c564b", lw=1.0, ls="-.", zorder=4, label="path of G (axle centre)")
    ax.plot(f[:, 0], f[:, 1], color="#1f77b4", lw=1.6, marker=".", ms=4, zorder=4, label="path of F (arm mount)")
    ax.plot(e[:, 0], e[:, 1], color="black", lw=1.6, marker=".", ms=4, zorder=4, label="end-effector path")
    bal = result.balance
    if bal is not None:  # the ZMP without load and at m_load; the dotted polygons are the support at each snapshot
        z0 = np.where(drawable[:, None], bal.zmp_nl, np.nan)
        ax.plot(z0[:, 0], z0[:, 1], color=ZMP_COLOR, lw=1.0, ls=":", zorder=4, label="ZMP without load")
        load = result.capacity.m_load
        if math.isfinite(load) and load > 0:
            z = np.where(drawable[:, None], bal.zmp(load), np.nan)
            ax.plot(z[:, 0], z[:, 1], color=ZMP_COLOR, lw=1.6, zorder=4,
                    label="ZMP with m_load (support polygon dotted)")  # m_load: the title's
    if bad.any():
        shown = bad & drawable
        pts = tip[shown]
        ax.plot(pts[:, 0], pts[:, 1], "x", color=UNREALIZABLE_COLOR, ms=7, mew=1.6, zorder=6,
                label=f"unrealizable points ({int(bad.sum())} of {m})")
        lost = bad & ~drawable  # the motion left the task there: mark the commanded positions instead
        if lost.any():
            ref = pos.commanded_tip[lost]
            ax.plot(ref[:, 0], ref[:, 1], "o", mfc="none", mec=UNREALIZABLE_COLOR, ms=6, mew=1.2, zorder=6,
                    label=f"task not followed ({int(lost.sum())} points, at the commanded position)")

    if show_limit and lim is not None:
        k = lim.row
        what = "limiting point" if result.capacity.realizable else "first unrealizable point"
        _draw_robot(ax, outline, pos.joints[k], pos.centre[k], pos.theta0[k], LIMIT_COLOR, lw=1.2,
                    alpha=0.9, zorder=5, fill=0.03)
        ax.plot(*lim.ee_xy, "*", ms=16, color=LIMIT_COLOR, mec="black", mew=0.6, zorder=7,
                label=f"{what} ({joint_label(lim.joint_name)}, k = {k + 1})")
        ax.annotate(f"{what}: ({lim.ee_xy[0]:.3f}, {lim.ee_xy[1]:.3f}) m\nt = {lim.t:.3g} s, "
                    f"{joint_label(lim.joint_name)} (red: the robot there)", lim.ee_xy, xytext=(0.985, 0.025),
                    textcoords="axes fraction", ha="right", va="bottom", fontsize=8.5, color=LIMIT_COLOR,
                    bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": LIMIT_COLOR, "alpha": 0.85},
                    arrowprops={"arrowstyle": "-", "color": LIMIT_COLOR, "lw": 0.8}, zorder=8)

    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    handles, names = ax.get_legend_handles_labels()
    if labels:
        handles, names = handles + snapshots, names + [h.get_label() for h in snapshots]
    fig.legend(handles, names, loc="outside lower center", ncols=3, framealpha=0.9)
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=mpl.colors.ListedColormap(cmap(np.linspace(0, 0.9, 256))))
    fig.colorbar(sm, ax=ax, label="snapshot time t [s]", shrink=0.7, pad=0.02)
    suptitle(fig, result, "motion along the trajectory")
    keep_apart(fig, labels)  # close snapshots' time labels ran into each other; the colour bar gives every time
    return fig


def side_figure(result: Result) -> Figure:
    """A URDF arm seen from the side: snapshots of the chain in the plane of the base's start heading (horizontal
    distance along it, height), the tool's path, with the ground line."""
    import matplotlib as mpl

    pos = result.positions
    mot = result.motion
    t, m = mot.t, mot.t.size
    joints = pos.joints3
    heading = float(mot.q[0, 2])
    along = np.array([math.cos(heading), math.sin(heading)])
    finite = np.all(np.isfinite(joints.reshape(m, -1)), axis=1)
    drawable = finite & ~np.isin(mot.code, (NOT_FOLLOWED, NONFINITE))
    fig = new_figure(10.0, 5.6)
    ax = fig.add_subplot()
    cmap = mpl.colormaps["viridis"]
    norm = mpl.colors.Normalize(vmin=float(t[0]), vmax=float(t[-1]) if m > 1 else float(t[0]) + result.task.duration)
    x = joints[..., :2] @ along  # (m, count): distance along the start heading
    z = joints[..., 2]
    labels = []
    for k in _snapshot_indices(pos, drawable, None):
        color = cmap(norm(t[k]) * 0.9)
        ax.plot(x[k], z[k], color=color, lw=2.4, alpha=0.85, solid_capstyle="round", zorder=2)
        ax.plot(x[k, :-1], z[k, :-1], "o", ms=4, mfc="white", mec=color, mew=1.1, zorder=3)
        labels.append(ax.annotate(f"t = {t[k]:.3g} s", (x[k, -1], z[k, -1]), xytext=(5, 6),
                                  textcoords="offset points", fontsize=7.5, color=color, zorder=6,
                                  bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.7}))
    tool = np.where(drawable, x[:, -1], np.nan), np.where(drawable, z[:, -1], np.nan)
    ax.plot(*tool, color="black", lw=1.6, marker=".", ms=4, zorder=4, label="tool path")
    lim = result.capacity.limiting
    if lim is not None and math.isfinite(result.capacity.m_load) and drawable[lim.row]:
        k = lim.row
        ax.plot(x[k], z[k], color=LIMIT_COLOR, lw=1.8, zorder=5,
                label=f"limiting point ({joint_label(lim.joint_name)}, k = {k + 1})")
    ax.axhline(0.0, color="0.4", lw=1.0, zorder=1)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("distance along the start heading [m]")
    ax.set_ylabel("height z [m]")
    ax.legend(loc="upper left", framealpha=0.9)
    sm = mpl.cm.ScalarMappable(norm=norm, cmap=mpl.colors.ListedColormap(cmap(np.linspace(0, 0.9, 256))))
    fig.colorbar(sm, ax=ax, label="snapshot time t [s]", shrink=0.8, pad=0.02)
    suptitle(fig, result, "side view")
    keep_apart(fig, labels)
    return fig
