"""What every `dlcc` command shares (`cli.options`, and the parser of `cli`), through the real entry point: --debug
before or after the command, output paths checked before any work, every command's help, and the shared options
parsed alike on every command."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest
from conftest import dlcc, write

from dlcc_sym import cli
from dlcc_sym.cli.options import check_out_dir
from dlcc_sym.errors import DlccError, ParameterError
from dlcc_sym.io import config

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
CASE1 = (EXAMPLES / "paper_case1.toml").read_text()


# ---------------------------------------------------------------- --debug
@pytest.mark.parametrize("argv", [("--debug", "run", "{}"), ("run", "--debug", "{}"), ("--debug", "check", "{}"),
                                  ("check", "{}", "--debug")], ids=" ".join)
def test_debug_before_or_after_the_command_shows_the_traceback_and_exits_2(argv, tmp_path, capsys):
    path = write(tmp_path, CASE1.replace("grid = 40", "grid = 0"))
    rc, out, err = dlcc(*(a.format(path) for a in argv), capsys=capsys)
    assert rc == 2
    assert "Traceback" in err and "ConfigError" in err
    assert err.strip().splitlines()[-1].startswith("dlcc: error: trajectory.grid:")


def test_without_debug_a_bad_file_is_one_line(tmp_path, capsys):
    path = write(tmp_path, CASE1.replace("grid = 40", "grid = 0"))
    rc, out, err = dlcc("run", path, capsys=capsys)
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- output paths checked first
def _bad_outputs(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "README.md"
    a_file.write_text("not a directory\n")
    return {"file": a_file, "under_a_file": a_file / "sub", "proc": Path("/proc/forbidden")}


@pytest.mark.parametrize("where", ["file", "under_a_file", "proc"])
@pytest.mark.parametrize("command", [("run", EXAMPLES / "paper_case1.toml", "--no-plots"), ("codegen",),
                                     ("paper", "--no-plots"), ("optimize", "-K", "2", "--no-plots"),
                                     ("bench",)], ids=lambda c: c[0])
def test_bad_output_paths_are_refused_before_the_work_naming_out(command, where, tmp_path, capsys, monkeypatch):
    out = _bad_outputs(tmp_path)[where]
    if where == "proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    import optim.report

    def no_work(*args, **kwargs):
        raise AssertionError("the work started before the output path was checked")

    monkeypatch.setattr(config, "run", no_work)
    monkeypatch.setattr(optim.report, "study", no_work)
    monkeypatch.setattr("benchmarks.evaluator.run_in_child", no_work)
    monkeypatch.setattr("benchmarks.evaluator.run", no_work)
    rc, stdout, err = dlcc(*command, "--out", out, capsys=capsys)
    assert rc == 2, err
    assert err.startswith("dlcc: error: --out:") and len(err.strip().splitlines()) == 1
    assert str(out) in err
    assert stdout == ""  # no table printed: nothing was computed


def test_the_output_check_leaves_no_trace(tmp_path):
    out = tmp_path / "a" / "b" / "c"
    assert check_out_dir(out) == out
    assert not (tmp_path / "a").exists()
    existing = tmp_path / "here"
    existing.mkdir()
    check_out_dir(existing)
    assert existing.is_dir() and not any(existing.iterdir())
    with pytest.raises(ParameterError, match="--out"):
        check_out_dir("  ")


# ---------------------------------------------------------------- help and quiet
@pytest.mark.parametrize("command", ["paper", "run", "check", "codegen", "bench", "optimize"])
def test_every_command_help_has_a_description(command, capsys):
    rc, out, _ = dlcc(command, "--help", capsys=capsys)
    assert rc == 0
    # argparse prints: usage (one or more lines), a blank line, the description, a blank line, the arguments
    blocks = out.split("\n\n")
    assert len(blocks) >= 3
    assert not blocks[1].lstrip().startswith(("positional arguments", "options")), blocks[1]
    assert len(blocks[1].split()) >= 5


# ---------------------------------------------------------------- the shared options, once
def _shape(action: argparse.Action) -> tuple:
    """What an option's definition fixes but its help and default: how it parses."""
    return (type(action), tuple(action.option_strings), action.nargs, action.const, action.choices, action.metavar,
            action.type)


def test_shared_options_parse_as_cli_options_defines_them_on_every_command():
    """--out, --json, --no-plots, --quiet and --debug are, on every command that takes them, the options
    `cli.options` defines (same action, arguments, choices and type; the help and the default are the command's):
    a command that defined one of them itself, differently, fails here."""
    from dlcc_sym.cli import options

    made = {}
    for add in (lambda p: options.add_out(p, "h"), options.add_json, options.add_no_plots, options.add_quiet,
                options.add_debug):
        reference = argparse.ArgumentParser(add_help=False)
        add(reference)
        made.update({a.option_strings[0]: _shape(a) for a in reference._actions})
    parser = cli.build_parser()
    commands = next(a for a in parser._actions if a.dest == "command").choices
    seen = set()
    for name, command in commands.items():
        for action in command._actions:
            for option in set(action.option_strings) & set(made):
                seen.add(option)
                assert _shape(action) == made[option], f"dlcc {name} {option}"
    assert seen == set(made)  # every shared option is used somewhere (the check looks at something)


def test_shared_options_behave_alike_on_every_command():
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    for name in ("paper", "run"):
        json_action = next(a for a in sub[name]._actions if a.dest == "json")
        assert json_action.choices == ["-"]
    for name in ("paper", "run", "optimize"):
        plots = next(a for a in sub[name]._actions if a.dest == "no_plots")
        assert plots.default is False and plots.nargs == 0


# ---------------------------------------------------------------- options checked before any work
def test_a_bad_figure_workers_value_is_refused_before_the_evaluation(tmp_path, capsys, monkeypatch):
    """DLCC_FIGURE_WORKERS=abc was refused only after the evaluation and results.json."""
    import dlcc_sym.io.config as cfg

    monkeypatch.setenv("DLCC_FIGURE_WORKERS", "abc")
    monkeypatch.setattr(cfg, "run", lambda case: pytest.fail("evaluated before the environment was checked"))
    for argv in (["run", EXAMPLES / "three_link.toml"], ["paper"]):
        rc, _, err = dlcc(*argv, "--out", tmp_path / "o", capsys=capsys)
        assert rc == 2 and err.startswith("dlcc: error: DLCC_FIGURE_WORKERS='abc': not a whole number"), err
        assert not (tmp_path / "o").exists()

    def stop(case):  # noqa: ANN001, ANN202
        raise DlccError("evaluated")

    monkeypatch.setattr(cfg, "run", stop)
    rc, _, err = dlcc("run", EXAMPLES / "three_link.toml", "--no-plots", "--out", tmp_path / "o", capsys=capsys)
    assert err == "dlcc: error: evaluated\n"  # no figures: the variable does not matter
