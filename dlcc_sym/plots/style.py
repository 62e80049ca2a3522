"""What every figure shares: the canvas and its PNG (`new_figure`, `save_png`), the rc style and the colours, the
title with the case's assumptions (`suptitle`), the time axis with the grid index, and the shading of unrealizable
points. matplotlib is imported inside the functions."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..pipeline.capacity import OK
from ..pipeline.evaluate import Result

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.text import Text

DPI = 120
PNG_COMPRESSION = 1
"""zlib level of the PNGs: level 1 writes them in a third of the time of PIL's default 6, files ~8 % larger."""

STYLE = {
    "font.size": 10,
    "axes.titlesize": 10.5,
    "axes.labelsize": 10,
    "legend.fontsize": 8.5,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "figure.titlesize": 12,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "lines.linewidth": 1.6,
    "savefig.facecolor": "white",
}
UNREALIZABLE_COLOR = "#d62728"
LIMIT_COLOR = "#d62728"
ZMP_COLOR = "#6a3d9a"
"""The zero-moment point and the tip-over limit."""
GUARANTEED_COLOR = "#8c564b"
"""The guaranteed load over tolerances: its band, line and star on the allowable-load figure."""
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#17becf", "#bcbd22", "#e377c2", "#7f7f7f")
"""Joint colours, without the red kept for the limit and unrealizable points."""
WIDE_PALETTE = ("#1f77b4", "#aec7e8", "#ff7f0e", "#ffbb78", "#2ca02c", "#98df8a", "#9467bd", "#c5b0d5", "#8c564b",
                "#c49c94", "#e377c2", "#f7b6d2", "#7f7f7f", "#c7c7c7", "#bcbd22", "#dbdb8d", "#17becf", "#9edae5")
"""matplotlib's tab20 without its two reds: the joint colours of robots with more motors than PALETTE has."""


def new_figure(width: float, height: float) -> Figure:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: Path) -> None:
    """Write `fig` as a PNG, drawn once: the layout done first, then one draw (savefig draws the whole figure twice,
    the first time only to run the layout); the pixels are savefig's. Written to a temporary name, then renamed."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine("none")
    fig.patch.set_facecolor(STYLE["savefig.facecolor"])
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:  # written whole or not at all: a worker stopped mid-draw leaves no truncated PNG behind
        fig.canvas.print_png(tmp, pil_kwargs={"compress_level": PNG_COMPRESSION})
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def keep_apart(fig: Figure, labels: list[Text], *, pad: float = 2.0) -> list[Text]:
    """Remove each label that would overlap one kept before it (the first and the last are tried first, then the
    others in order), where the figure draws them: its layout done here once, for good (`save_png` then draws
    without redoing it, so removing a label moves nothing), and the axes' aspect applied (no draw: that doubled a
    motion figure's time). Returns the labels kept, in their order."""
    if len(labels) < 2:
        return list(labels)
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine("none")
    for ax in {text.axes for text in labels}:  # the data limits as drawn: an equal aspect moves them
        ax.apply_aspect()
    kept: list[int] = []
    boxes: list[Any] = []
    for i in [0, len(labels) - 1, *range(1, len(labels) - 1)]:
        box = labels[i].get_window_extent().padded(pad)
        if any(box.overlaps(b) for b in boxes):
            labels[i].remove()
        else:
            kept.append(i)
            boxes.append(box)
    return [labels[i] for i in sorted(kept)]


def fmt_kg(x: float) -> str:
    if math.isinf(x):
        return "unbounded"
    return f"{x:.3f} kg" if abs(x) < 1e5 else f"{x:.3g} kg"


def _title(result: Result, what: str) -> str:
    return f"{result.name}: {what}  —  m_load = {fmt_kg(result.capacity.m_load)}"


def _assumptions(result: Result) -> list[str]:
    """Short lines of the key assumptions behind the numbers."""
    robot, task, opts = result.robot, result.task, result.options
    links = ", ".join(f"{link.mass:g}" for link in robot.links)
    lengths = ", ".join(f"{link.length:g}" for link in robot.links)
    end = "incl. t = T" if task.include_end else "t_k = (k−1)T/m"
    arm = f"links {lengths} m, {links} kg" if robot.urdf is None else \
        f"URDF {Path(robot.urdf.path).name} ({robot.n} joints, {robot.urdf.inertia.total_mass:.3g} kg moving)"
    motion = (f"redundancy: {result.redundancy.name}; {task.time_law} time law" if result.redundancy is not None
              else f"joint trajectory {Path(task.source).name}")
    return [f"{motion}, T = {task.duration:g} s, m = {task.grid} points ({end}); counted limits: {opts.counted}",
            f"{arm}; l0 = {robot.base.l0:g} m; end-effector mass {robot.ee_mass:g} kg; "
            f"arm motors {_arm_motors(robot)}"]


def _arm_motors(robot: Any) -> str:
    """The arm motors in joint order: one entry if all are equal, else runs of equal motors by joint number."""
    specs = [f"{m.stall_torque:g} N·m / {m.no_load_speed:g} rad/s" for m in robot.arm_motors]
    if len(set(specs)) == 1:
        return specs[0]
    runs: list[tuple[int, int, str]] = []  # (first joint, last joint, motor), 1-based
    for j, spec in enumerate(specs, start=1):
        if runs and runs[-1][2] == spec:
            runs[-1] = (runs[-1][0], j, spec)
        else:
            runs.append((j, j, spec))
    return ", ".join(f"joint {a}: {spec}" if a == b else f"joints {a}–{b}: {spec}" for a, b, spec in runs)


def suptitle(fig: Figure, result: Result, what: str) -> None:
    """Title, status (if not ok) and assumptions, wrapped to the figure's width."""
    import textwrap

    width = max(60, int(fig.get_figwidth() * 12.5))
    lines = textwrap.wrap(_title(result, what), width)
    status = result.capacity.status
    if status != "ok":
        lines += textwrap.wrap(status, width, max_lines=2, placeholder=" …")
    for line in _assumptions(result):
        lines += textwrap.wrap(line, width)
    fig.suptitle("\n".join(lines), fontsize=10, linespacing=1.35)


def bad_points(result: Result) -> np.ndarray:
    """(m,) bool: grid points where some counted joint (or the motion itself) is unrealizable."""
    cap = result.capacity
    code = cap.code[:, cap.counted] if cap.counted.any() else cap.code
    return np.any(code != OK, axis=1) | (result.motion.code != OK)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Contiguous runs [i, j] (inclusive) where mask is True."""
    runs = []
    k = 0
    while k < mask.size:
        if mask[k]:
            j = k
            while j + 1 < mask.size and mask[j + 1]:
                j += 1
            runs.append((k, j))
            k = j + 1
        else:
            k += 1
    return runs


def grid_step(result: Result) -> float:
    """s between grid points; a one-point grid's point owns the whole duration T (t_k = (k−1)·T/m, m = 1)."""
    t = result.motion.t
    return float(t[1] - t[0]) if t.size > 1 else result.task.duration / max(result.task.grid, 1)


def time_span(result: Result) -> tuple[float, float]:
    """The time axis: half a grid step either side of the grid; for one point, the motion's [0, T] padded."""
    t, dt = result.motion.t, grid_step(result)
    if t.size > 1:
        return float(t[0]) - dt / 2, float(t[-1]) + dt / 2
    return float(t[0]) - 0.05 * dt, float(t[0]) + 1.05 * dt


def shade_bad(ax: Axes, t: np.ndarray, bad: np.ndarray, dt: float, *, label: bool = False) -> None:
    """Shade the time spans of unrealizable points (half a grid step dt either side)."""
    for i, (a, b) in enumerate(_runs(bad)):
        ax.axvspan(t[a] - dt / 2, t[b] + dt / 2, color=UNREALIZABLE_COLOR, alpha=0.10, lw=0,
                   label="unrealizable points" if label and i == 0 else None)


def mark_limit_time(ax: Axes, result: Result) -> None:
    lim = result.capacity.limiting
    if lim is not None and math.isfinite(result.capacity.m_load):
        ax.axvline(lim.t, color=LIMIT_COLOR, ls=":", lw=1.0, alpha=0.8)


def k_axis(ax: Axes, t: np.ndarray) -> None:
    """A secondary x-axis on top with the 1-based grid index k (the grid is uniform)."""
    if t.size < 2:
        return
    dt = float(t[1] - t[0])
    t0 = float(t[0])
    sec = ax.secondary_xaxis("top", functions=(lambda x: (x - t0) / dt + 1, lambda k: (k - 1) * dt + t0))
    sec.set_xlabel("grid point k", fontsize=9)
    sec.tick_params(labelsize=8)


def time_limits(ax: Axes, result: Result) -> None:
    ax.set_xlim(*time_span(result))


def joint_colors(count: int) -> list[Any]:
    """`count` distinct colours for the motors (arm joints 1..n, then the wheels), none of them the limit's red.

    PALETTE up to 8 motors, WIDE_PALETTE up to 18; beyond that evenly spaced hues outside the red band,
    alternately dark and light so that neighbours differ in two ways.
    """
    if count <= len(PALETTE):
        return list(PALETTE[:count])
    if count <= len(WIDE_PALETTE):
        return list(WIDE_PALETTE[:count])
    from matplotlib.colors import hsv_to_rgb

    hues = np.linspace(0.06, 0.94, count)
    return [tuple(hsv_to_rgb((h, 0.85, 0.6 if i % 2 else 0.95))) for i, h in enumerate(hues)]


def theta_label(i: int, *, rate: bool = False) -> str:
    """mathtext for θ_i (or its rate): the subscript braced, so θ_10 is not typeset as θ₁0."""
    return rf"$\dot\theta_{{{i}}}$" if rate else rf"$\theta_{{{i}}}$"


def joint_label(name: str) -> str:
    return name.replace("joint", "joint ").replace("wheel_", "wheel ")
