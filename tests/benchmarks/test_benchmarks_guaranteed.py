"""benchmarks.guaranteed: bench.md's guaranteed-load section says when and at what load it was measured."""

from __future__ import annotations

from benchmarks import guaranteed as bench


def _rep(**extra):
    row = {"case": "case1", "m": 40, "nominal_s": 1e-4, "guaranteed_s": 5e-4, "ratio": 5.0}
    return {"rows": [row], "target_ratio": 2.0, **extra}


def test_the_section_states_its_own_load_and_time():
    """A section measured in a run of its own (spliced beside the rest of bench.md) names that run's load and time,
    so its times are not read against the other sections' at another load."""
    lines = bench.markdown(_rep(load=4.7, measured="2026-12-22 00:10 UTC"), lambda s: f"{s * 1e6:.0f} µs")
    assert "at load 4.7" in lines[0] and "2026-12-22 00:10 UTC" in lines[0]
    assert lines[-1] == "| case1 | 40 | 100 µs | 500 µs | 5.0 |"


def test_a_section_without_its_load_says_so():
    assert "not recorded" in bench.markdown(_rep(), str)[0]
