"""The payload map's figure: the capacity per cell as a heat map with the robot's outline, and the binding limit
per cell beside it (`dlcc map`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..pipeline.map import PayloadMap
from .motion import base_outline
from .style import joint_colors, new_figure, save_png


class _Outline:
    """What `motion.base_outline` reads of a result: the robot."""

    def __init__(self, robot: object) -> None:
        self.robot = robot


def _draw_base(ax: object, pm: PayloadMap) -> None:
    """The base at G = origin, heading 0: seen from above (body, wheels, support polygon), or from the side (the
    ground line and the body's length) on a vertical map."""
    outline = base_outline(_Outline(pm.robot))  # type: ignore[arg-type]
    if pm.axes[1] == "z":
        body = outline["body"]
        ax.axhline(0.0, color="0.3", lw=1.0)
        ax.plot([body[:, 0].min(), body[:, 0].max()], [0.0, 0.0], color="black", lw=4, solid_capstyle="butt",
                label="the base (side)")
        return
    for key, style in (("body", dict(color="black", lw=1.2)), ("support", dict(color="black", lw=1.0, ls=":"))):
        if key in outline:
            pts = outline[key]
            ax.plot(pts[:, 0], pts[:, 1], **style)
    for side in ("wheel_right", "wheel_left"):
        w = outline[side]
        ax.fill(w[:, 0], w[:, 1], color="black", alpha=0.8, lw=0)
    ax.plot(0.0, 0.0, "+", color="black", ms=8)
    ax.plot(pm.robot.base.l0, 0.0, "o", mfc="white", mec="black", ms=5)


def map_figure(pm: PayloadMap) -> object:
    import matplotlib as mpl

    fig = new_figure(13.0, 6.4)
    left, right = fig.subplots(1, 2)
    du, dv = (pm.u[1] - pm.u[0]) if pm.u.size > 1 else pm.spec.cell, (pm.v[1] - pm.v[0]) if pm.v.size > 1 \
        else pm.spec.cell
    edges_u = np.append(pm.u - du / 2, pm.u[-1] + du / 2)
    edges_v = np.append(pm.v - dv / 2, pm.v[-1] + dv / 2)
    value = pm.m_load
    finite = np.isfinite(value)
    shown = np.where(finite, value, np.nan)
    cmap = mpl.colormaps["viridis"].with_extremes(bad=(0.93, 0.93, 0.93))
    # the scale ends at the 95th percentile: next to a support edge the lever rule's load grows without bound
    top = float(np.percentile(shown[finite], 95)) if finite.any() else 1.0
    mesh = left.pcolormesh(edges_u, edges_v, np.ma.masked_invalid(shown), cmap=cmap, vmin=0.0, vmax=max(top, 1e-9),
                           shading="flat")
    fig.colorbar(mesh, ax=left, label="m_load at the best pose found [kg]", shrink=0.85,
                 extend="max" if finite.any() and np.nanmax(shown) > top else "neither")
    unbounded = np.isinf(value)
    if unbounded.any():
        left.pcolormesh(edges_u, edges_v, np.ma.masked_where(~unbounded, np.ones_like(value)),
                        cmap=mpl.colors.ListedColormap(["#fde725"]), shading="flat")
    unreachable = np.isnan(value)
    left.contourf(pm.u, pm.v, unreachable.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
    names = sorted({b for b in pm.binding.ravel() if b})
    colors = dict(zip(names, joint_colors(max(len(names), 1)), strict=False))
    index = np.full(value.shape, np.nan)
    for i, name in enumerate(names):
        index[pm.binding == name] = i
    if names:
        right.pcolormesh(edges_u, edges_v, np.ma.masked_invalid(index),
                         cmap=mpl.colors.ListedColormap([colors[n] for n in names]), vmin=-0.5,
                         vmax=len(names) - 0.5, shading="flat")
    right.contourf(pm.u, pm.v, unreachable.astype(float), levels=[0.5, 1.5], colors="none", hatches=["//"])
    handles = [mpl.patches.Patch(color=colors[n], label=n) for n in names]
    handles.append(mpl.patches.Patch(facecolor="white", edgecolor="0.5", hatch="//", label="unreachable"))
    if unbounded.any():
        handles.append(mpl.patches.Patch(color="#fde725", label="unbounded (no counted limit feels the load)"))
    right.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9, title="binding limit")
    for ax in (left, right):
        _draw_base(ax, pm)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{pm.axes[0]} [m] (base frame, G at the origin)")
        ax.set_ylabel(f"{pm.axes[1]} [m]")
    spec = pm.spec
    where = ("the arm's plane" if pm.robot.urdf is None else
             f"z = {pm.points[0, 0, 2]:.3g} m" if pm.axes[1] == "y" else "the vertical plane y = 0")
    held = "held still" if spec.accel is None else f"tool accelerating at {tuple(spec.accel)} m/s² from rest"
    best = f"{np.nanmax(shown):.3f} kg" if finite.any() else "-"
    # never a finite cell called the largest beside unbounded ones
    best = f"{int(unbounded.sum())} cells unbounded, largest finite {best}" if unbounded.any() else f"largest {best}"
    fig.suptitle(f"{pm.name}: payload map on {where}, {spec.cell:g} m cells, {held}; counted: {pm.counted}; "
                 f"{best}\n"
                 f"each cell at the best of {spec.candidates} poses projected from {spec.samples} samples of the "
                 "arm's joint ranges (a lower bound of the best pose's capacity; no collision check)", fontsize=10)
    return fig


def write_map_figure(pm: PayloadMap, path: Path) -> Path:
    save_png(map_figure(pm), path)
    return path
