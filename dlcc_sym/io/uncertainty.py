"""A config's [uncertainty] table: the tolerances of the guaranteed load (docs/config.md, `model.uncertainty`).

Every tolerance is `<quantity>_rel` (a fraction of the nominal value) and/or `<quantity>_abs` (in its SI unit); given
both, the radius is their sum. `mass`, `com`, `inertia` apply to every arm body, a `[uncertainty.linkK]` table's to
body K (1-based) alone, key by key.
"""

from __future__ import annotations

import math
import re
from typing import Any

from ..errors import ConfigError, ParameterError
from ..jsonable import number as _num
from ..model.uncertainty import LinkTolerance, Tolerance, Uncertainty
from ..pipeline.evaluate import Case
from ..pipeline.guaranteed import Guaranteed
from .tables import Table

LINK_QUANTITIES = {"mass": "kg", "com": "m", "inertia": "kg·m²"}
OTHER_QUANTITIES = {"ee_mass": "kg", "base_mass": "kg", "base_inertia": "kg·m²", "stall_torque": "N·m",
                    "no_load_speed": "rad/s", "h_base": "m", "h_arm": "m", "margin": "m"}
NOT_YET = {"mu": "the friction coefficient"}
"""Tolerances the guaranteed load does not handle yet: refused by name (mu is read only by the traction limit,
which the guaranteed load does not cover)."""


def _keys(quantities: dict[str, str]) -> list[str]:
    return [f"{q}_{s}" for q in quantities for s in ("rel", "abs")]


def _tolerance(t: Table, quantity: str, unit: str) -> Tolerance | None:
    rel, ab = f"{quantity}_rel", f"{quantity}_abs"
    if rel not in t and ab not in t:
        return None
    return Tolerance(t.number(rel, "a fraction of the nominal value", sign="nonnegative", default=0.0),
                     t.number(ab, unit, sign="nonnegative", default=0.0))


def _link(t: Table) -> LinkTolerance:
    return LinkTolerance(*(_tolerance(t, q, u) for q, u in LINK_QUANTITIES.items()))


def read_uncertainty(value: Any, n: int) -> Uncertainty:
    """The [uncertainty] table of an arm of n bodies; a `ConfigError` naming the key at fault."""
    if isinstance(value, dict):
        for key in value:
            base = re.sub(r"_(rel|abs)$", "", key)
            if base in NOT_YET:
                raise ConfigError(f"uncertainty.{key}: a tolerance on {NOT_YET[base]} is not handled yet (only the "
                                  "traction limit reads it, and the guaranteed load does not cover traction); remove "
                                  "it")
    links = [f"link{k}" for k in range(1, n + 1)]
    t = Table(value, "uncertainty", _keys(LINK_QUANTITIES) + _keys(OTHER_QUANTITIES) + links)
    per_link = tuple((k, _link(Table(t.raw(f"link{k}", ""), f"uncertainty.link{k}", _keys(LINK_QUANTITIES))))
                     for k in range(1, n + 1) if f"link{k}" in t)
    other = {q: _tolerance(t, q, u) or Tolerance() for q, u in OTHER_QUANTITIES.items()}
    try:
        return Uncertainty(links=_link(t), per_link=per_link, **other)
    except ParameterError as exc:
        raise ConfigError(str(exc)) from exc


def guaranteed_dict(g: Guaranteed, n: int) -> dict[str, Any]:
    """results.json's `guaranteed` entry of a case (docs/results.md); `n` the arm's joints (`joint` is the 1-based
    arm joint where one limits, else the column's name, as in the nominal `limiting`)."""
    cap, lim, v = g.capacity, g.limiting, g.vertex
    return {
        "m_load_kg": _num(g.m_load),
        "nominal_kg": _num(g.nominal),
        "status": cap.status,
        "min_load_kg": _num(cap.c_min * cap.trial_load),
        "covers": [name for name, on in zip(cap.columns, cap.counted, strict=True) if on],
        "limiting": None if lim is None else {"joint": lim.joint if lim.joint <= n else lim.joint_name,
                                              "joint_name": lim.joint_name, "k": lim.k,
                                              "t": lim.t, "side": lim.side},
        "vertex": None if v is None else {
            "sense": "upper" if v.sense > 0 else "lower",
            "parameters": [{"name": name, "nominal": a, "value": b} for name, a, b in v.moved]},
        "allowable_load_kg": [_num(x) for x in cap.allowable_min],
        "tolerances": g.uncertainty.describe(),
    }


def guaranteed_line(g: Guaranteed) -> str:
    """One line for the table: where the guaranteed load is decided and the binding robot."""
    lim, v = g.limiting, g.vertex
    share = f" ({g.m_load / g.nominal:.1%} of the nominal)" if 0 < g.nominal < math.inf else ""
    if lim is None:
        return f"guaranteed over the tolerances: {g.capacity.status}"
    side = "" if lim.side is None else f", {lim.side.replace('_', ' ')}"
    text = f"guaranteed over the tolerances{share}: {lim.joint_name} at k = {lim.k}, t = {lim.t:.3f} s{side}"
    if g.capacity.status != "ok":
        return f"{text}; {g.capacity.status}"
    if v is not None:
        text += "; binding robot: " + ", ".join(f"{name} {b:.6g} ({a:.6g})" for name, a, b in v.moved)
    return text


def nominal_only(case: Case, command: str) -> Case:
    """`case`, refused in one line if it has an [uncertainty] table: `command` computes nominal loads only (the
    guaranteed load is `dlcc run`'s, `dlcc paper`'s and `dlcc sweep/solve/fastest --guaranteed`'s so far), and a
    table it would not read is not ignored silently."""
    if case.uncertainty is not None:
        raise ConfigError(f"uncertainty: dlcc {command} does not compute the guaranteed load yet (dlcc run and dlcc "
                          "sweep/solve/fastest --guaranteed do); remove the [uncertainty] table for it")
    return case


def tolerances_with_flag(case: Case, guaranteed: bool, command: str) -> Case:
    """`case`, refused in one line where its [uncertainty] table and `command`'s --guaranteed do not come together
    (a table the command would not read is not ignored silently; the flag needs the tolerances)."""
    if case.uncertainty is not None and not guaranteed:
        raise ConfigError(f"uncertainty: dlcc {command} computes the nominal load unless given --guaranteed; give "
                          "--guaranteed for the load every robot within the tolerances carries, or remove the "
                          "[uncertainty] table")
    if guaranteed and case.uncertainty is None:
        raise ConfigError("--guaranteed: the config has no [uncertainty] table (the tolerances, docs/config.md)")
    return case


def uncertainty_table(tolerances: dict[str, Any]) -> dict[str, Any]:
    """results.json's `guaranteed.tolerances` as the [uncertainty] table it came from (`report.from_result`)."""
    def keys(entry: dict[str, Any]) -> dict[str, float]:
        return {f"{q}_{s}": entry[q][s] for q in entry if q != "link" for s in ("rel", "abs")}

    table: dict[str, Any] = keys(tolerances.get("links", {}))
    table.update({f"link{e['link']}": keys(e) for e in tolerances.get("per_link", [])})
    table.update(keys({q: tolerances[q] for q in OTHER_QUANTITIES if q in tolerances}))
    return table
