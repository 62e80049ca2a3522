"""The C source (`compiled/csource.py`, `compiled/lanes.py`): the hand-written drivers are C files of the package
(compiled/c), copied whole into the generated dlcc_model.c and dlcc_model.h; what Python writes around them is
only this model's #defines; they build warning-free with and without lanes; and an edit of them reaches the cache's
lookup keys."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from dlcc_sym.chain.structure import structure_of
from dlcc_sym.compiled import build, csource, lanes, runtime
from dlcc_sym.errors import CodegenError

needs_cc = pytest.mark.skipif(build.find_compiler() is None, reason="no C compiler")
C_FILES = sorted(p.name for p in csource.C_DIR.iterdir() if p.suffix in (".c", ".h"))


def _kernels(case):
    return runtime.kernels_for(structure_of(case.robot, case.task, case.redundancy))


def _strip_comments(text: str) -> str:
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def test_the_hand_written_files_are_in_the_sources_whole(cases):
    """Each file of compiled/c is in dlcc_model.c or dlcc_model.h as it is (an exported library needs no other
    file), and the driver part that Python writes around them (`csource._driver` without the lanes and the files)
    is preprocessor lines only: sizes and lists of inputs, no C statement."""
    k = _kernels(cases["case1"])
    src, with_rms = csource.sources(k), csource.sources(k, continuous=True)
    assert C_FILES == ["dlcc_api.h", "dlcc_continuous.c", "dlcc_continuous.h", "dlcc_driver.c", "dlcc_driver.h",
                       "dlcc_lanes.c", "dlcc_lanes.h"]
    for name in C_FILES:
        text = (csource.C_DIR / name).read_text()
        assert text in with_rms[csource.SOURCE] or text in with_rms[csource.HEADER], name
        # the continuous torque's only in an export that asks for it: the compiled path's text is as without it
        assert (text in src[csource.SOURCE] or text in src[csource.HEADER]) == ("continuous" not in name), name
    assert with_rms[csource.SOURCE].startswith(src[csource.SOURCE])
    generated = csource._driver(k)
    for part in (lanes.lanes_source(k), *((csource.C_DIR / n).read_text() for n in C_FILES)):
        generated = generated.replace(part, "")
    lines = [line for line in _strip_comments(generated).splitlines() if line.strip()]
    assert lines and all(line.startswith("#") for line in lines), lines
    assert "#define DLCC_INVARIANT(F) F(p, 14) F(waypoints, 8) F(durations, 1) F(trial_load, 1) F(stall, 4) " \
           "F(no_load, 4)" in generated


def test_an_edit_of_a_hand_written_c_file_gives_new_lookup_keys(monkeypatch):
    """The index maps a lookup key (the structure and the generating code) to a library: an edit of c/dlcc_driver.c
    that left the key alone would keep serving the library built from the old driver."""
    driver = csource.C_DIR / "dlcc_driver.c"
    real = Path.read_bytes
    build.code_hash.cache_clear()
    try:
        before = build.code_hash()
        monkeypatch.setattr(Path, "read_bytes", lambda p: real(p) + (b"\n/* edited */\n" if p == driver else b""))
        build.code_hash.cache_clear()
        assert build.code_hash() != before
    finally:
        monkeypatch.undo()
        build.code_hash.cache_clear()


def test_a_kernel_whose_inputs_the_driver_passes_otherwise_is_refused(cases, monkeypatch):
    """The drivers pass each kernel's inputs in a fixed order (`KERNEL_INPUTS`): a kernel that takes them in
    another is a CodegenError naming it, not a library that reads dt where it wants t."""
    k = _kernels(cases["case1"])
    csource.check_inputs(k)
    monkeypatch.setitem(csource.KERNEL_INPUTS, "rk4", ("q", "dt", "t", "REF", "c"))
    with pytest.raises(CodegenError, match=r"the rk4 kernel takes \['q', 't', 'dt', 'p'"):
        csource.sources(k)


@needs_cc
@pytest.mark.parametrize("variant", [("-mavx2",), (), ("-DDLCC_NO_LANES",)], ids=["avx", "sse2", "no-lanes"])
def test_the_library_builds_without_a_warning(cases, tmp_path, variant):
    """-Wall -Wextra -Werror on footprint's model (a support: an input after no_load) with four lanes, two lanes and
    none (the scalar drivers alone)."""
    from dlcc_sym.io import config

    case = config.load(Path(__file__).resolve().parents[2] / "examples" / "footprint.toml")
    for name, text in csource.sources(_kernels(case)).items():
        (tmp_path / name).write_text(text)
    made = subprocess.run([build.find_compiler(), "-O1", "-Wall", "-Wextra", "-Werror", *variant, "-c", "-o",
                           str(tmp_path / "m.o"), str(tmp_path / csource.SOURCE)], capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
