"""The paper's worked example (Section 5, Appendix A) with every value it does not print stated as an assumption.

Given by the paper (NOTES.md): l0 = 0.40 m, l1 = l2 = 0.50 m, motors alike with w_nl = 3.5 rad/s and
k1 = 63.22 N·m (our reading of the garbled "22.631"), T = 2 s, m = 40 grid points, the task vectors below.
Assumed (not printed): uniform links of 5 kg (lc = l/2, I = m l²/12), end-effector mass 0, the cubic time law,
the A-7 grid t_k = (k−1)·T/m, base 50 kg and 2.0 kg·m² about G, wheel radius 0.10 m, half track 0.25 m, wheel motors
30 N·m stall / 25 rad/s no-load, base heading 0 at the start of both cases, the elbow branch theta2 > 0.
"""

from __future__ import annotations

import dataclasses

from ..model.robot import Robot
from ..model.support import Support
from ..model.uncertainty import LinkTolerance, Tolerance, Uncertainty
from ..pipeline.evaluate import Case

PAPER_VALUES = {"case1": 37.147, "case2": 20.188}
"""kg, m_load as printed in the paper."""
PAPER_LIMITING_POINT = {"case1": (1.276, 0.612), "case2": (0.5, 0.0)}
"""m, the end-effector point where the paper reports the limit."""

PAPER_SUPPORT = Support(points=((0.0, -0.25), (0.0, 0.25), (0.5, 0.20), (0.5, -0.20)), h_base=0.25, h_arm=0.60,
                        margin=0.0, g=9.81, mu=None)
"""Our assumption, not the paper's (the paper ignores stability): the drive wheels at (0, ±0.25) m and two casters at
(0.5, ±0.20) m from G, G 0.25 m and the arm's plane 0.60 m above the ground, no ZMP margin, no traction limit."""

PAPER_TOLERANCES = Uncertainty(links=LinkTolerance(mass=Tolerance(rel=0.10), inertia=Tolerance(rel=0.10)),
                               stall_torque=Tolerance(rel=0.05), no_load_speed=Tolerance(rel=0.05))
"""Our assumption for `dlcc paper`'s guaranteed loads: ±10 % on every link's mass and inertia, ±5 % on every motor's
stall torque and no-load speed (the mass centres, the base and the end effector exact)."""


def paper_robot() -> Robot:
    """The paper's robot as the shipped Case 1 file describes it (the one copy of its values)."""
    return paper_cases()[0].robot


def paper_cases() -> list[Case]:
    """The two cases, read from the shipped config files dlcc_sym/io/data/paper_case1.toml and paper_case2.toml
    (the values above, as `dlcc run` reads any config)."""
    from .config import DATA_DIR, load  # config builds on this module's Case

    return [load(DATA_DIR / f"paper_{name}.toml") for name in PAPER_VALUES]


def tipover_cases(cases: list[Case] | None = None) -> list[Case]:
    """The paper's cases on the assumed footprint `PAPER_SUPPORT`, counting the arm motors and tip-over: named
    "<case>_tipover"."""
    out = []
    for c in cases if cases is not None else paper_cases():
        robot = dataclasses.replace(c.robot, support=PAPER_SUPPORT)
        options = dataclasses.replace(c.options, counted="arm+tipover")
        out.append(dataclasses.replace(c, name=f"{c.name}_tipover", title=f"{c.title}, with tip-over", robot=robot,
                                       options=options))
    return out
