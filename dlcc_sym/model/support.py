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

COLLINEAR_TOL = 1e-9
"""A contact set whose every triangle has an area below this fraction of the support's squared size lies on one line
(its equilibrium does not fix the loads): it is never taken as the solution."""
MAX_CONTACTS = 8
"""With traction, at most this many contact points: the normal-load model has one piece per set of bearing casters,
2^(points − 2) − 1 of them (127 at 9 points), each in every traction column's expression at every grid point."""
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
        the normal-load model, an interior one too (at most `MAX_CONTACTS` points).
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
    stiffness : tuple of float or None
        The vertical stiffness of each contact point's support, in the order of `points` (N/m or any common unit:
        only their ratios matter), for the traction limit's normal loads (a rigid base on compliant supports with
        lift-off, docs/design.md); None: equal stiffnesses.
    """

    points: tuple[tuple[float, float], ...]
    h_base: float
    h_arm: float
    margin: float = 0.0
    g: float = 9.81
    mu: float | None = None
    stiffness: tuple[float, ...] | None = None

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
        self._check_stiffness(len(pts))
        if self.mu is not None and len(pts) > MAX_CONTACTS:
            raise ParameterError(f"support.points: traction (mu) takes at most {MAX_CONTACTS} contact points, got "
                                 f"{len(pts)}; list the ones that bear (the normal-load model has a piece per set of "
                                 "bearing casters)")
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

    def _check_stiffness(self, points: int) -> None:
        if self.stiffness is None:
            return
        try:
            k = tuple(self.stiffness)
        except TypeError:
            raise ParameterError("support.stiffness: give one number per contact point, in the order of "
                                 "support.points") from None
        if len(k) != points:
            raise ParameterError(f"support.stiffness: {len(k)} values for {points} contact points; give one per "
                                 "point, in the order of support.points")
        for i, v in enumerate(k):
            _finite(f"support.stiffness[{i}]", v, minimum=0.0, strict=True)
        object.__setattr__(self, "stiffness", tuple(float(v) for v in k))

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

    def contact_order(self, half_track: float) -> list[int]:
        """The points' indices in the traction limit's contact order: the right and left drive wheels, then the
        casters in their order among the points; an error without a caster."""
        right, left = self.drive_wheels(half_track)
        casters = [i for i in range(len(self.points)) if i not in (right, left)]
        if not casters:
            raise ParameterError("support.points: traction needs at least one caster besides the two drive wheels")
        return [right, left, *casters]

    def contact_rows(self, half_track: float) -> np.ndarray:
        """(sets, contacts, 3) the traction limit's contact sets' rows (`piece_rows`) in `contact_order`, from the
        points and their stiffnesses."""
        order = self.contact_order(half_track)
        k = np.ones(len(self.points)) if self.stiffness is None else np.asarray(self.stiffness)
        return piece_rows(np.asarray(self.points)[order], k[order])

    def vector(self, half_track: float) -> np.ndarray:
        """The numeric model input `support`, in the order of `SupportSymbols.create`: g, h_base, h_arm, margin,
        mu, per edge its normal and offset, and with traction the contact sets' rows (`contact_rows`)."""
        values = [self.g, self.h_base, self.h_arm, self.margin, 0.0 if self.mu is None else self.mu]
        for e in self.edges:
            values += [e.normal[0], e.normal[1], e.offset]
        if self.mu is not None:
            values += self.contact_rows(half_track).ravel().tolist()
        return np.asarray(values, dtype=float)

    def layout(self) -> SupportLayout:
        return SupportLayout(len(self.edges), self.mu is not None, len(self.points) if self.mu is not None else 0)


@dataclass(frozen=True)
class SupportLayout:
    """What of the support fixes the symbolic model: the number of polygon edges, whether traction is modelled and,
    with traction, the number of contact points."""

    edges: int
    traction: bool
    contacts: int = 0

    @property
    def size(self) -> int:
        return 5 + 3 * self.edges + (contacts_size(self.contacts) if self.traction else 0)


@dataclass(frozen=True)
class SupportSymbols:
    """The symbolic `support` input; its order is `Support.vector()`."""

    vector: ca.SX
    g: ca.SX
    h_base: ca.SX
    h_arm: ca.SX
    margin: ca.SX
    mu: ca.SX
    normals: tuple[ca.SX, ...]
    offsets: tuple[ca.SX, ...]
    rows: ca.SX
    """With traction the contact sets' rows (`piece_rows`, flattened row by row); empty without."""
    contacts: int = 0

    @classmethod
    def create(cls, layout: SupportLayout) -> SupportSymbols:
        return cls.of(layout, ca.SX.sym("support", layout.size))

    @classmethod
    def of(cls, layout: SupportLayout, v: ca.SX) -> SupportSymbols:
        """The support's quantities as views of the input vector v (`layout.size` values)."""
        e = [v[5 + 3 * i: 8 + 3 * i] for i in range(layout.edges)]
        at = 5 + 3 * layout.edges
        return cls(v, v[0], v[1], v[2], v[3], v[4], tuple(x[0:2] for x in e), tuple(x[2] for x in e),
                   v[at:layout.size], layout.contacts if layout.traction else 0)


def caster_sets(contacts: int) -> tuple[tuple[int, ...], ...]:
    """The contact sets of the traction limit's normal-load model, each the two drive wheels (0, 1) and a nonempty
    set of the casters 2..contacts−1, in the order of their bit masks."""
    casters = range(2, contacts)
    return tuple((0, 1, *(c for c in casters if mask >> (c - 2) & 1)) for mask in range(1, 2 ** (contacts - 2)))


def contacts_size(contacts: int) -> int:
    """The number of values `piece_rows` gives for a support of `contacts` points."""
    return len(caster_sets(contacts)) * contacts * 3


def piece_rows(points: np.ndarray, stiffness: np.ndarray) -> np.ndarray:
    """(sets, contacts, 3) rows per contact set (`caster_sets`), points (contacts, 2) in the order right wheel, left
    wheel, casters (m, base frame), stiffness (contacts,) any common unit (only ratios matter): row i maps (W, Q_x,
    Q_y) to contact i's load where it is in the set, and to minus its extension load k_i a_i·λ where it is not
    (`limits.grip`). A set whose contacts lie on one line gets rows that never hold (−W >= 0)."""
    pts = np.asarray(points, float)
    k = np.asarray(stiffness, float)
    p = len(pts)
    a = np.column_stack([np.ones(p), pts])
    size = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1]))
    out = []
    for s in caster_sets(p):
        idx = list(s)
        area = max(abs(np.linalg.det(a[list(t)])) for t in itertools.combinations(idx, 3))
        if area <= COLLINEAR_TOL * size**2:
            out.append(np.tile([-1.0, 0.0, 0.0], (p, 1)))  # −W >= 0: never
            continue
        m = a[idx].T @ (k[idx, None] * a[idx])
        rows = k[:, None] * (a @ np.linalg.inv(m))  # k_i a_iᵀ M⁻¹: the load or the extension load
        sign = np.where(np.isin(np.arange(p), idx), 1.0, -1.0)
        out.append(sign[:, None] * rows)
    return np.asarray(out)
