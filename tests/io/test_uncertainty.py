"""A config's [uncertainty] table: the tolerances it reads, and what it refuses in one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from dlcc_sym import ConfigError, LinkTolerance, Tolerance, Uncertainty
from dlcc_sym.io import config

ROOT = Path(__file__).resolve().parents[2]
CASE1 = (ROOT / "examples" / "paper_case1.toml").read_text()


def _load(tmp_path: Path, table: str, text: str = CASE1):
    path = tmp_path / "case.toml"
    path.write_text(text + "\n" + table)
    return config.load(path)


def test_the_table_gives_the_tolerances(tmp_path):
    case = _load(tmp_path, """[uncertainty]
mass_rel = 0.1
com_abs = 0.01
inertia_rel = 0.1
inertia_abs = 0.001
stall_torque_rel = 0.05
no_load_speed_abs = 0.1
ee_mass_rel = 0.2
base_mass_abs = 5.0
base_inertia_rel = 0.1
[uncertainty.link2]
com_rel = 0.05
""")
    assert case.uncertainty == Uncertainty(
        links=LinkTolerance(Tolerance(0.1), Tolerance(0, 0.01), Tolerance(0.1, 0.001)),
        per_link=((2, LinkTolerance(com=Tolerance(0.05))),), ee_mass=Tolerance(0.2), base_mass=Tolerance(0, 5.0),
        base_inertia=Tolerance(0.1), stall_torque=Tolerance(0.05), no_load_speed=Tolerance(0, 0.1))
    assert case.uncertainty.link(2) == LinkTolerance(Tolerance(0.1), Tolerance(0.05), Tolerance(0.1, 0.001))
    assert _load(tmp_path, "").uncertainty is None


@pytest.mark.parametrize("table, message", [
    ("[uncertainty]\nmu_rel = 0.1", "uncertainty.mu_rel: a tolerance on the friction coefficient is not handled yet"),
    ("[uncertainty]\nh_base_abs = 0.01", "uncertainty.h_base: this robot has no support polygon"),
    ("[uncertainty]\nmass = 0.1", "uncertainty.mass: unknown key; did you mean 'mass_rel'?"),
    ("[uncertainty]\ndamping_rel = 0.1", "uncertainty.damping_rel: unknown key"),  # friction: no tolerance
    ("[uncertainty]\ncoulomb_abs = 1", "uncertainty.coulomb_abs: unknown key"),
    ("[uncertainty.link3]\nmass_rel = 0.1", "uncertainty.link3: unknown key; did you mean 'link2'?"),
    ("[uncertainty]\nmass_rel = -0.1", "uncertainty.mass_rel: must be zero or positive"),
    ("[uncertainty.link1]\nmass_abs = 6", "uncertainty: link1.mass's interval 5 ± 6 reaches below 0"),
    ("[uncertainty]\ncom_abs = 0.3", "uncertainty.com: link 1's mass centre 0.25 ± 0.3 m leaves the link"),
    ("[uncertainty]\nstall_torque_rel = 1", "uncertainty.stall_torque: joint1's interval 63.22 ± 63.22 reaches 0"),
])
def test_what_it_refuses(tmp_path, table, message):
    with pytest.raises(ConfigError) as err:
        _load(tmp_path, table)
    assert str(err.value).startswith(message)
