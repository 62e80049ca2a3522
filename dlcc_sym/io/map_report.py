"""A payload map's CSV (one row per cell) and JSON summary (`dlcc map`)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..model.joint_trajectory import arm_names
from ..pipeline.map import PayloadMap


def _kg(v: float) -> str:
    if math.isnan(v):
        return "unreachable"
    return "inf" if math.isinf(v) else repr(float(v))


def write_csv(pm: PayloadMap, path: Path) -> Path:
    """u, v (the plane's axes), x, y, z (m, base frame), m_load_kg ("unreachable", "inf" where unbounded), the
    binding column, the reason, and the best pose found (x_f, y_f, theta0, the arm joints)."""
    names = ["x_f", "y_f", "theta0", *arm_names(pm.robot)]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([pm.axes[0], pm.axes[1], "x", "y", "z", "m_load_kg", "binding", "reason", *names])
        for i in range(pm.v.size):
            for j in range(pm.u.size):
                q = pm.q[i, j]
                w.writerow([repr(float(pm.u[j])), repr(float(pm.v[i])), *[repr(float(c)) for c in pm.points[i, j]],
                            _kg(pm.m_load[i, j]), pm.binding[i, j], pm.reason[i, j],
                            *["" if not np.isfinite(x) else repr(float(x)) for x in q]])
    return path


def summary(pm: PayloadMap, seconds: float) -> dict[str, Any]:
    """The map in numbers: cells, reachable and unbounded cells (inf: no counted limit feels the load), the largest
    finite cell and where (None where no cell is finite), the smallest, the binding columns' counts."""
    value = pm.m_load
    reach = ~np.isnan(value)
    finite = np.isfinite(value)
    best = np.unravel_index(np.nanargmax(np.where(finite, value, -np.inf)), value.shape) if finite.any() else None
    counts: dict[str, int] = {}
    for b in pm.binding[reach].ravel():
        counts[b or "none"] = counts.get(b or "none", 0) + 1
    s = pm.spec
    return {"name": pm.name, "plane": pm.axes, "cell_m": s.cell, "cells": int(value.size),
            "reachable": int(reach.sum()),
            "unbounded": int(np.isinf(value).sum()), "samples": s.samples, "candidates": s.candidates,
            "seed": s.seed, "accel_m_s2": None if s.accel is None else list(s.accel), "counted": pm.counted,
            "largest_finite_kg": None if best is None else float(value[best]),
            "largest_finite_at_m": None if best is None else pm.points[best].tolist(),
            "smallest_reachable_kg": float(np.min(value[finite])) if finite.any() else None,
            "binding_cells": counts, "seconds": seconds}


def largest_line(s: dict[str, Any]) -> str:
    """The summary's largest cell in words: how many cells are unbounded, then the largest finite one ("-" where
    none is), so a 0 kg cell is never called the largest beside unbounded ones."""
    best = "-" if s["largest_finite_kg"] is None else \
        f"{s['largest_finite_kg']:.3f} kg at ({', '.join(f'{c:.3f}' for c in s['largest_finite_at_m'])}) m"
    if not s["unbounded"]:
        return f"largest {best}"
    return f"{s['unbounded']} unbounded (no counted limit feels the load), largest finite {best}"


def write_summary(pm: PayloadMap, path: Path, seconds: float) -> Path:
    path.write_text(json.dumps(summary(pm, seconds), indent=1) + "\n")
    return path
