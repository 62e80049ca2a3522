"""The base's support on the ground: contact points, the support polygon, heights for the tip-over balance.

Model (docs/design.md, "Tip-over and traction"): ground plane z = 0, gravity g along −z. The base's mass centre G is
at height `h_base`; the arm moves in the horizontal plane z = `h_arm`, where every link's mass centre, the
end-effector mass and the load sit. Bodies move horizontally and rotate about z only, so each body adds its weight
and its d'Alembert force −m·a at its mass centre and no moment about a horizontal axis.

Contact points are given in the base frame: origin G, x along the heading, y to the left. The support polygon is
their convex hull; each edge e is the line n_e·p = c_e with n_e its outward unit normal. The ZMP stays at least
`margin` inside edge e exactly when the stabilising moment about the (shifted) edge,
S_e = W·(c_e − margin) − n_e·Q_b, is non-negative; W = g·Σm_i is the weight and Q_b = Rᵀ Σ m_i (g (r_i − G) −
z_i a_i) the gravito-inertial moment vector about G in the base frame (ZMP − G = Q_b / W).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import ParameterError

TIPOVER_AXIS_TOL = 1e-9
"""m: a drive wheel is recognised among the support points within this distance of (0, ±half_track); two contact
points this close are the same point (refused)."""


def _finite(name: str, value: float, *, minimum: float | None = None, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    if minimum is not None and (v < minimum or (strict and v == minimum)):
        raise ParameterError(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return v


def convex_hull(points: np.ndarray) -> list[int]:
    """Indices of the hull's vertices in counter-clockwise order (Andrew's monotone chain; collinear points on an
    edge are dropped)."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))

    def cross(o: int, a: int, b: int) -> float:
        return float((points[a][0] - points[o][0]) * (points[b][1] - points[o][1])
                     - (points[a][1] - points[o][1]) * (points[b][0] - points[o][0]))

    lower: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 0:
            lower.pop()
        lower.append(i)
    upper: list[int] = []
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 0:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def inradius(edges: tuple[Edge, ...]) -> float:
    """m, the radius of the largest circle inside the convex polygon with these edges (its Chebyshev radius): the
    largest margin for which some point lies at least that far inside every edge.

    The linear programme max r s.t. n_e·p + r <= c_e has its optimum at a vertex where three of its constraints are
    active; a polygon has a handful of edges, so every triple is tried."""
    best = 0.0
    for trio in itertools.combinations(edges, 3):
        a = np.array([[e.normal[0], e.normal[1], 1.0] for e in trio])
        if abs(np.linalg.det(a)) < 1e-12:
            continue
        x, y, r = np.linalg.solve(a, np.array([e.offset for e in trio]))
        scale = max(abs(e.offset) for e in edges) + abs(r)
        if all(e.normal[0] * x + e.normal[1] * y + r <= e.offset + 1e-12 * scale for e in edges):
            best = max(best, float(r))
    return best


@dataclass(frozen=True)
class Edge:
    """One edge of the support polygon, from point `a` to point `b` (base frame, counter-clockwise).

    normal : outward unit normal n_e. offset : c_e = n_e·a (m); a point p is inside when n_e·p <= c_e.
    """

    a: tuple[float, float]
    b: tuple[float, float]
    normal: tuple[float, float]
    offset: float

    @property
    def name(self) -> str:
        return f"({self.a[0]:g}, {self.a[1]:g})-({self.b[0]:g}, {self.b[1]:g})"


@dataclass(frozen=True)
class Support:
    """The base's ground contact and the heights of the tip-over balance: with a support, the zero-moment point
    must stay inside the support polygon (the `TipOver` limit) and, with `mu`, the drive wheels' ground forces
    within friction (the `Traction` limit).

    Attributes
    ----------
    points : tuple of (float, float)
        Contact points (x, y) in m, base frame (origin G, x forward, y left), e.g. the drive wheels at
        (0, ±half_track) and the casters. At least 3, not all on one line, each listed once, G inside the hull or
        on an edge. The tip-over limit uses their convex hull only: a point inside it (or on an edge between two
        corners) changes nothing there. With traction (`mu`) every point that is not a drive wheel is a caster of
        the normal-load model, an interior one too: the casters are lumped at their centroid.
    h_base : float
        m, height of the base's mass centre G above the ground.
    h_arm : float
        m, height of the arm's plane (every link's mass centre, the end-effector mass and the load).
    margin : float
        m, the ZMP must stay at least this far inside every edge (0: on the edge is still stable); below the
        polygon's `inradius`, or no point is that far inside every edge.
    g : float
        m/s², gravity.
    mu : float or None
        Friction coefficient of the drive wheels; None: no traction limit.
    """

    points: tuple[tuple[float, float], ...]
    h_base: float
    h_arm: float
    margin: float = 0.0
    g: float = 9.81
    mu: float | None = None

    def __post_init__(self) -> None:
        try:
            pts = tuple((float(p[0]), float(p[1])) for p in self.points)
        except (TypeError, ValueError, IndexError):
            raise ParameterError("support.points: give a list of [x, y] pairs (m, base frame)") from None
        for i, p in enumerate(self.points):
            if len(p) != 2:
                raise ParameterError(f"support.points[{i}]: give [x, y] (m, base frame), got {len(p)} values")
            _finite(f"support.points[{i}][0]", p[0])
            _finite(f"support.points[{i}][1]", p[1])
        object.__setattr__(self, "points", pts)
        for (i, p), (j, r) in itertools.combinations(enumerate(pts), 2):
            if math.hypot(p[0] - r[0], p[1] - r[1]) <= TIPOVER_AXIS_TOL:
                raise ParameterError(f"support.points[{j}]: ({r[0]:g}, {r[1]:g}) m repeats points[{i}]; list each "
                                     "contact point once (a repeated point would count twice as a caster)")
        _finite("support.h_base", self.h_base, minimum=0.0)
        _finite("support.h_arm", self.h_arm, minimum=0.0)
        _finite("support.margin", self.margin, minimum=0.0)
        _finite("support.g", self.g, minimum=0.0, strict=True)
        if self.mu is not None:
            _finite("support.mu", self.mu, minimum=0.0, strict=True)
        if len(pts) < 3:
            raise ParameterError(f"support.points: the support polygon needs at least 3 contact points, got {len(pts)}")
        hull = convex_hull(np.asarray(pts))
        if len(hull) < 3:
            raise ParameterError("support.points: all contact points lie on one line; the support polygon has no area")
        edges = self.edges
        inside = min(e.offset for e in edges)  # G = (0, 0): n·G − c = −c must be <= 0 for every edge
        scale = max(max(abs(x), abs(y)) for x, y in pts)
        if inside < -1e-12 * scale:
            worst = min(edges, key=lambda e: e.offset)
            raise ParameterError(f"support.points: the base's mass centre G (the origin) lies outside the support "
                                 f"polygon, {-worst.offset:.4g} m beyond the edge {worst.name}")
        if self.margin > 0:
            fits = inradius(edges)
            if self.margin >= fits:
                raise ParameterError(f"support.margin: {self.margin:g} m leaves no point that far inside every edge "
                                     f"of the support polygon (the robot would always tip over); the largest margin "
                                     f"that fits is below {fits:.4g} m, the radius of the largest circle inside it")

    @property
    def edges(self) -> tuple[Edge, ...]:
        """The hull's edges, counter-clockwise, with outward normals."""
        pts = np.asarray(self.points)
        hull = convex_hull(pts)
        out = []
        for i, j in zip(hull, hull[1:] + hull[:1], strict=True):
            a, b = pts[i], pts[j]
            d = b - a
            n = np.array([d[1], -d[0]]) / float(np.hypot(d[0], d[1]))  # right of a counter-clockwise edge: outward
            out.append(Edge((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), (float(n[0]), float(n[1])),
                            float(n @ a)))
        return tuple(out)

    @property
    def interior(self) -> tuple[int, ...]:
        """Indices of the contact points that are not corners of the support polygon (inside it, or on an edge
        between two corners): they do not change the tip-over limit; with traction they are casters."""
        corners = set(convex_hull(np.asarray(self.points)))
        return tuple(i for i in range(len(self.points)) if i not in corners)

    def drive_wheels(self, half_track: float) -> tuple[int, int]:
        """Indices of the right and left drive wheels, (0, −half_track) and (0, +half_track), among the points."""
        found = []
        for y in (-half_track, half_track):
            at = [i for i, (px, py) in enumerate(self.points) if math.hypot(px, py - y) <= TIPOVER_AXIS_TOL]
            if not at:
                raise ParameterError(f"support.points: traction (mu) needs the drive wheels among the contact "
                                     f"points, at (0, {y:g}) m (the base's half_track)")
            found.append(at[0])
        return found[0], found[1]

    def casters(self, half_track: float) -> np.ndarray:
        """(x, y) of the contact points that are not drive wheels, m, base frame."""
        wheels = set(self.drive_wheels(half_track))
        return np.array([p for i, p in enumerate(self.points) if i not in wheels], dtype=float).reshape(-1, 2)

    def caster_centroid(self, half_track: float) -> tuple[float, float]:
        """The casters lumped at their centroid (the statically determinate normal-load model)."""
        c = self.casters(half_track)
        if len(c) == 0:
            raise ParameterError("support.points: traction needs at least one caster besides the two drive wheels")
        cx, cy = c.mean(axis=0)
        if abs(cx) <= TIPOVER_AXIS_TOL:
            raise ParameterError("support.points: the casters' centroid lies on the wheel axle (x = 0): the normal "
                                 "loads of wheels and casters are then not determined")
        return float(cx), float(cy)

    def vector(self, half_track: float) -> np.ndarray:
        """The numeric model input `support`, in the order of `SupportSymbols.create`."""
        cx, cy = self.caster_centroid(half_track) if self.mu is not None else (1.0, 0.0)
        values = [self.g, self.h_base, self.h_arm, self.margin, 0.0 if self.mu is None else self.mu, cx, cy]
        for e in self.edges:
            values += [e.normal[0], e.normal[1], e.offset]
        return np.asarray(values, dtype=float)

    def layout(self) -> SupportLayout:
        return SupportLayout(len(self.edges), self.mu is not None)


@dataclass(frozen=True)
class SupportLayout:
    """What of the support fixes the symbolic model: the number of polygon edges and whether traction is modelled."""

    edges: int
    traction: bool

    @property
    def size(self) -> int:
        return 7 + 3 * self.edges


@dataclass(frozen=True)
class SupportSymbols:
    """The symbolic `support` input; its order is `Support.vector()`."""

    vector: ca.SX
    g: ca.SX
    h_base: ca.SX
    h_arm: ca.SX
    margin: ca.SX
    mu: ca.SX
    caster: ca.SX
    normals: tuple[ca.SX, ...]
    offsets: tuple[ca.SX, ...]

    @classmethod
    def create(cls, layout: SupportLayout) -> SupportSymbols:
        v = ca.SX.sym("support", layout.size)
        e = [v[7 + 3 * i: 10 + 3 * i] for i in range(layout.edges)]
        return cls(v, v[0], v[1], v[2], v[3], v[4], v[5:7], tuple(x[0:2] for x in e), tuple(x[2] for x in e))
