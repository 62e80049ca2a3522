"""Figures of a study: m_load against the varied key (one key: a line; two keys on a grid: a heat map; otherwise
one scatter panel per key), marked by the binding limit; and the m_load curve of a search."""

from __future__ import annotations

import math
from pathlib import Path

from .keys import label
from .run import Row, Study
from .search import Search

MARKERS = "os^Dv<>pP*hX"


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _limit(r: Row) -> str:
    return "failed" if r.status == "failed" else (r.limit or "none")


def _marked(ax, xs: list[float], ys: list[float], labels: list[str], *, legend: bool = True, **kw) -> None:
    """Scatter, one marker per binding limit; with `legend`, its legend right of the axes (over the data it hid
    designs of a dense sweep)."""
    for i, name in enumerate(sorted(set(labels))):
        pts = [(x, y) for x, y, lab in zip(xs, ys, labels, strict=True) if lab == name]
        style = {"marker": "x", "color": "0.5"} if name == "failed" else {"marker": MARKERS[i % len(MARKERS)], **kw}
        ax.scatter([p[0] for p in pts], [p[1] for p in pts], label=f"binding: {name}", zorder=3, **style)
    if legend:
        _outside(ax)


def _outside(ax) -> None:
    """The axes' legend beside them, not over the data."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _y(r: Row) -> float:
    return r.m_load if r.status != "failed" and math.isfinite(r.m_load) else 0.0


def sweep_figure(study: Study, rows: list[Row], out: Path) -> Path:
    """out/m_load.png (`sweep_plot`)."""
    plt = _pyplot()
    fig = sweep_plot(study, rows)
    path = out / "m_load.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sweep_plot(study: Study, rows: list[Row]):  # noqa: ANN201 (a matplotlib Figure, imported lazily)
    """m_load against the varied keys (their units on the axes), marked by the binding limit."""
    plt = _pyplot()
    names = study.keys
    grid2 = len(names) == 2 and study.samples is None and min(len(v.values) for v in study.varies) > 1
    if grid2:
        fig, ax = plt.subplots(figsize=(7, 5.5))
        _heat_map(ax, fig, study, rows)
    else:
        fig, axes = plt.subplots(1, len(names), figsize=(6 * len(names) + 1.5, 4.5), squeeze=False)
        for i, (ax, name) in enumerate(zip(axes[0], names, strict=True)):
            pts = sorted(rows, key=lambda r: r.values[i])
            xs, ys = [r.values[i] for r in pts], [_y(r) for r in pts]
            if len(names) == 1:  # the line breaks at a failed design (plotted at 0 as a cross, not joined)
                ax.plot(xs, [y if r.status != "failed" else math.nan for r, y in zip(pts, ys, strict=True)], "-",
                        color="0.6", zorder=1)
            _marked(ax, xs, ys, [_limit(r) for r in pts], legend=i == len(names) - 1)
            ax.set_xlabel(label(name))
            ax.set_ylabel("m_load [kg]")
            ax.grid(alpha=0.3)
    fig.suptitle(f"{Path(study.config_path).name}: m_load over {len(rows)} designs (failed designs at 0)")
    fig.tight_layout()
    return fig


def _heat_map(ax, fig, study: Study, rows: list[Row]) -> None:
    import numpy as np

    xv, yv = sorted(study.varies[0].values), sorted(study.varies[1].values)
    z = np.full((len(yv), len(xv)), np.nan)
    ix = {v: i for i, v in enumerate(xv)}
    iy = {v: i for i, v in enumerate(yv)}
    for r in rows:
        z[iy[r.values[1]], ix[r.values[0]]] = _y(r)
    z = np.where(np.isinf(z), np.nan, z)
    mesh = ax.pcolormesh(xv, yv, z, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="m_load [kg]")
    if len(rows) <= 400:
        _marked(ax, [r.values[0] for r in rows], [r.values[1] for r in rows], [_limit(r) for r in rows],
                legend=False, facecolors="none", edgecolors="white", s=30)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)  # below: not over the map
    ax.set_xlabel(label(study.keys[0]))
    ax.set_ylabel(label(study.keys[1]))


def search_figure(search: Search, out: Path, name: str) -> Path:
    """out/<name>.png (`search_plot`)."""
    plt = _pyplot()
    fig = search_plot(search)
    path = out / f"{name}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def search_plot(search: Search):  # noqa: ANN201
    """The m_load samples against the key (its unit on the axis), the load and the answer."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 4.5))
    xs, ys = [c[0] for c in search.curve], [c[1] for c in search.curve]
    ax.plot(xs, ys, ".-", color="C0", label="m_load (evaluated)")
    ax.axhline(search.load, color="C3", ls="--", label=f"load {search.load:g} kg")
    ax.axvline(search.value, color="C2", ls=":", label=f"{search.key} = {search.value:.6g}")
    ax.set_xlabel(label(search.key))
    ax.set_ylabel("m_load [kg]")
    at = "" if search.row.k is None else f" at k = {search.row.k}"  # a whole-path limit ("joint1 RMS"): no point
    ax.set_title(f"binding: {search.row.limit or 'none'}{at}"
                 + ("" if search.monotone and search.monotone_overall else " (m_load not monotone)"))
    ax.grid(alpha=0.3)
    _outside(ax)
    fig.tight_layout()
    return fig
