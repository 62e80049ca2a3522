"""Parameter tolerances: the box of robots a guaranteed load holds for (`pipeline.guaranteed`).

Each uncertain parameter lies in nominal ± (rel·|nominal| + abs). The motion (task, resolution, q, q̇, q̈) is
kinematic and does not depend on any of them, so the box changes the torques, the support bands and the motor
lines only.

Which parameters: per arm body its mass, its mass centre (each coordinate: the planar link's distance along the
link, a URDF body's x, y, z in its joint frame) and its inertia about the mass centre (each entry of a URDF body's
tensor independently: a box that holds every tensor scaled by [1 − rel, 1 + rel]); the end-effector mass; the base's
mass and inertia about G; every motor's stall torque and no-load speed; the support's h_base, h_arm and margin. A
URDF arm's bodies are the model's: each moving joint's composite (`spatial.urdf.ArmInertia`); its fixed body
(base_link and what rides with it) is nominal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import ParameterError


def _number(where: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ParameterError(f"{where} must be a number, got {value!r}")
    if not (math.isfinite(value) and value >= 0):
        raise ParameterError(f"{where} must be finite and non-negative, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Tolerance:
    """The radius of a parameter's interval: nominal ± (rel·|nominal| + abs).

    Attributes
    ----------
    rel : float
        A fraction of the nominal value (0.1 for ±10 %).
    abs : float
        In the parameter's SI unit (kg, m, kg·m², N·m, rad/s).
    """

    rel: float = 0.0
    abs: float = 0.0

    def __post_init__(self) -> None:
        _number("Tolerance.rel", self.rel)
        _number("Tolerance.abs", self.abs)

    def radius(self, nominal: np.ndarray | float) -> np.ndarray:
        return self.rel * np.abs(np.asarray(nominal, dtype=float)) + self.abs

    @property
    def zero(self) -> bool:
        return self.rel == 0 and self.abs == 0


NONE = Tolerance()
SUPPORT_FIELDS = ("h_base", "h_arm", "margin")
"""The support's numbers a tolerance may move (`Support`'s fields of the same names)."""


@dataclass(frozen=True)
class LinkTolerance:
    """One arm body's tolerances (None: not given here; for `Uncertainty.links`, none given means exact).

    Attributes
    ----------
    mass : Tolerance or None
        kg.
    com : Tolerance or None
        m, each coordinate of the mass centre.
    inertia : Tolerance or None
        kg·m², each entry of the inertia about the mass centre.
    """

    mass: Tolerance | None = None
    com: Tolerance | None = None
    inertia: Tolerance | None = None

    def over(self, base: LinkTolerance) -> LinkTolerance:
        """These tolerances where given, `base`'s elsewhere."""
        return LinkTolerance(*(getattr(self, f.name) if getattr(self, f.name) is not None else getattr(base, f.name)
                               for f in fields(self)))


@dataclass(frozen=True)
class Uncertainty:
    """The tolerances a guaranteed load holds over (`pipeline.guaranteed.guaranteed`).

    Attributes
    ----------
    links : LinkTolerance
        Every arm body's tolerances.
    per_link : tuple of (int, LinkTolerance)
        1-based body numbers whose given fields replace `links`'.
    ee_mass : Tolerance
        kg, the end-effector mass.
    base_mass, base_inertia : Tolerance
        kg and kg·m² about G, the base's (p's m_base, i_base; a URDF arm's fixed body is nominal).
    stall_torque, no_load_speed : Tolerance
        N·m and rad/s, every motor's (arm joints and wheels).
    h_base, h_arm, margin : Tolerance
        m, the support's heights of the base's and the arm's mass centres and its stability margin (the tip-over
        limit's numbers; `Support`).
    """

    links: LinkTolerance = LinkTolerance()
    per_link: tuple[tuple[int, LinkTolerance], ...] = ()
    ee_mass: Tolerance = NONE
    base_mass: Tolerance = NONE
    base_inertia: Tolerance = NONE
    stall_torque: Tolerance = NONE
    no_load_speed: Tolerance = NONE
    h_base: Tolerance = NONE
    h_arm: Tolerance = NONE
    margin: Tolerance = NONE

    def __post_init__(self) -> None:
        object.__setattr__(self, "per_link", tuple((int(k), v) for k, v in self.per_link))
        seen = [k for k, _ in self.per_link]
        if len(set(seen)) != len(seen):
            raise ParameterError("uncertainty.per_link: each link at most once")

    def link(self, i: int) -> LinkTolerance:
        """Body i's (1-based) tolerances, every field set (zero where nothing is given)."""
        own = dict(self.per_link).get(i, LinkTolerance())
        merged = own.over(self.links)
        return LinkTolerance(*(getattr(merged, f.name) or NONE for f in fields(merged)))

    def check(self, n: int) -> None:
        """The per-link numbers name bodies 1..n."""
        for k, _ in self.per_link:
            if not 1 <= k <= n:
                raise ParameterError(f"uncertainty.link{k}: the arm has bodies 1..{n}")

    @property
    def inertial(self) -> bool:
        """Some tolerance moves an inertial parameter (the torques), not only the motors."""
        links = [self.links, *(v for _, v in self.per_link)]
        return any(t is not None and not t.zero for lt in links for t in (lt.mass, lt.com, lt.inertia)) or \
            not (self.ee_mass.zero and self.base_mass.zero and self.base_inertia.zero)

    def describe(self) -> dict[str, object]:
        """The tolerances as plain numbers (results.json's `guaranteed.tolerances`): each given one as {rel, abs}."""
        def tol(t: Tolerance) -> dict[str, float]:
            return {"rel": t.rel, "abs": t.abs}

        def link(lt: LinkTolerance) -> dict[str, object]:
            return {k: tol(getattr(lt, k)) for k in ("mass", "com", "inertia") if getattr(lt, k) is not None}

        out: dict[str, object] = {"links": link(self.links),
                                  "per_link": [{"link": k, **link(v)} for k, v in self.per_link]}
        for k in ("ee_mass", "base_mass", "base_inertia", "stall_torque", "no_load_speed", *SUPPORT_FIELDS):
            if not getattr(self, k).zero:
                out[k] = tol(getattr(self, k))
        return out
