"""The support polygon: its contact points (each once), the largest margin it allows, what a non-corner point is."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from conftest import dlcc, write

from dlcc_sym import ParameterError
from dlcc_sym.model.support import Support

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FOOTPRINT = [(0.0, -0.22), (0.0, 0.22), (0.45, 0.18), (0.45, -0.18)]


def test_a_point_listed_twice_is_refused_naming_both():
    """A repeated drive wheel counted as a caster at x = 0 and moved the casters' centroid: footprint.toml's traction
    limit fell from 15.3 to 1.9 kg with the same hull."""
    points = [FOOTPRINT[0], FOOTPRINT[1], FOOTPRINT[1], *FOOTPRINT[2:]]
    with pytest.raises(ParameterError, match=r"support.points\[2\]: \(0, 0.22\) m repeats points\[1\]"):
        Support(tuple(points), 0.2, 0.55, mu=0.8)
    with pytest.raises(ParameterError, match=r"support.points\[4\]: .* repeats points\[2\]"):
        Support((*FOOTPRINT, (0.45, 0.18 + 1e-12)), 0.2, 0.55)


@pytest.mark.parametrize(("points", "radius"), [
    # a rectangle: half its shorter side
    (((-0.1, -0.3), (0.5, -0.3), (0.5, 0.3), (-0.1, 0.3)), 0.3),
    # a triangle: its incircle, 2 area / perimeter
    (((-0.2, -0.3), (0.6, 0.0), (-0.2, 0.3)), 2 * (0.5 * 0.8 * 0.6) / (0.6 + 2 * math.hypot(0.8, 0.3))),
])
def test_inradius_is_the_incircle(points, radius):
    from dlcc_sym.model.support import inradius

    assert inradius(Support(points, 0.2, 0.5).edges) == pytest.approx(radius, rel=1e-12)


def test_inradius_of_the_footprint_by_tangency():
    """footprint.toml's trapezoid: the largest circle touches the axle edge x = 0 and both sides (centre (r, 0) by
    symmetry), found here by bisection on the distance to a side line, apart from the linear programme."""
    from dlcc_sym.model.support import inradius

    (x1, y1), (x2, y2) = FOOTPRINT[1], FOOTPRINT[2]

    def gap(r: float) -> float:  # distance from (r, 0) to the left side minus r
        return abs((y2 - y1) * r + x2 * y1 - y2 * x1) / math.hypot(x2 - x1, y2 - y1) - r

    lo, hi = 0.0, 0.3
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) > 0 else (lo, mid)
    assert 0.45 - lo > lo  # the front edge is farther: not a third tangent
    assert inradius(Support(tuple(FOOTPRINT), 0.2, 0.55).edges) == pytest.approx(lo, rel=1e-9)


def test_a_margin_the_polygon_cannot_hold_is_refused():
    """margin = 0.3 on footprint.toml's polygon was an unrealizable result ("the robot tips over") at every point."""
    from dlcc_sym.model.support import inradius

    fits = inradius(Support(tuple(FOOTPRINT), 0.2, 0.55).edges)
    Support(tuple(FOOTPRINT), 0.2, 0.55, margin=0.99 * fits)
    for margin in (fits, 0.3):
        with pytest.raises(ParameterError, match=rf"support.margin: .* below {fits:.4g} m"):
            Support(tuple(FOOTPRINT), 0.2, 0.55, margin=margin)


def test_check_says_what_a_point_inside_the_polygon_does(tmp_path, capsys):
    """A contact point that is not a corner changes nothing for tip-over; with mu it is a caster of the traction
    model: `dlcc check` says so, naming the point by its key."""
    text = (EXAMPLES / "footprint.toml").read_text().replace("[0.0, 0.22], [0.45", "[0.0, 0.22], [0.2, 0.0], [0.45")
    rc, out, err = dlcc("check", write(tmp_path, text), capsys=capsys)
    assert rc == 0, err
    (line,) = [line for line in out.splitlines() if line.strip().startswith("support:")]
    assert "5 contact points, a polygon of 4 edges" in line
    assert "base.support.points[2] is not a corner of the polygon: no effect on tip-over, a caster of the traction" \
        in line
    interior = Support(((0.0, -0.22), (0.0, 0.22), (0.2, 0.0), *FOOTPRINT[2:]), 0.2, 0.55)
    assert interior.interior == (2,)
    np.testing.assert_array_equal([e.offset for e in interior.edges],
                                  [e.offset for e in Support(tuple(FOOTPRINT), 0.2, 0.55).edges])
