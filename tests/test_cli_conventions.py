"""What every command does alike: bad output places are one-line errors before any work, outputs
appear together or not at all, interrupts are told as they happened, messages go through
logging (``-v``/``-q``), Python warnings are one line, ``--help`` shows every default."""

import argparse
import os
import warnings

import pytest

from contactlearn import __version__
from contactlearn.cli import build_parser, main
from contactlearn.fileio import write_text_atomic
from contactlearn.synthetic import cable_demo


@pytest.fixture(scope="module")
def cable_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("demo") / "cable.csv"
    cable_demo(seed=0).demo.to_csv(path)
    return path


def one_line_error(capsys):
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


def command_lines(demo, out):
    """Each command with output ``out`` and an input that would take time (or not exist)."""
    return {
        "fit": ["fit", str(demo), "-o", str(out)],
        "segment": ["segment", str(demo), "-o", str(out)],
        "lift": ["lift", "k.npz", "--camera", "c.json", "-o", str(out)],
        "replay": ["replay", "b.bag", "-m", "m.json", "--object-to-tcp", "t.json", "-o", str(out)],
    }


@pytest.mark.parametrize("command", ["fit", "segment", "lift", "replay"])
@pytest.mark.parametrize("place", ["a folder", "under a file", "a name too long"])
def test_a_bad_output_place_is_a_one_line_error_before_any_work(tmp_path, capsys, cable_csv, command, place):
    (tmp_path / "file").write_text("")
    out, expected = {
        "a folder": (tmp_path, "is a folder, expected a file name"),
        "under a file": (tmp_path / "file" / "out.csv", "file is not a folder"),
        "a name too long": (tmp_path / ("9" * 300), "cannot write there (File name too long)"),
    }[place]
    assert main(command_lines(cable_csv, out)[command]) == 1
    line = one_line_error(capsys)
    assert line.startswith(f"error: -o {out}: ") and expected in line
    assert os.listdir(tmp_path) == ["file"]


@pytest.mark.parametrize("command", ["segment", "lift", "replay"])
def test_plot_under_a_file_is_a_one_line_error(tmp_path, capsys, cable_csv, command):
    (tmp_path / "file").write_text("")
    args = command_lines(cable_csv, tmp_path / "out.csv")[command]
    assert main([*args, "--plot", str(tmp_path / "file" / "fig")]) == 1
    assert "--plot" in one_line_error(capsys) and os.listdir(tmp_path) == ["file"]


def test_fit_plot_folder_that_is_a_file_is_a_one_line_error(tmp_path, capsys, cable_csv):
    (tmp_path / "plots").write_text("")
    assert (
        main(["fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--plot", str(tmp_path / "plots")]) == 1
    )
    assert "--plot" in one_line_error(capsys) and os.listdir(tmp_path) == ["plots"]


@pytest.mark.parametrize("plot", ["seg", "folder", "seg.v2"])
def test_segment_plot_takes_a_folder_or_gets_png(tmp_path, capsys, cable_csv, plot):
    (tmp_path / "folder").mkdir()
    out = tmp_path / "labels.csv"
    assert main(["segment", str(cable_csv), "-o", str(out), "--plot", str(tmp_path / plot)]) == 0
    figure = tmp_path / "folder" / "segmentation.png" if plot == "folder" else tmp_path / f"{plot}.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.exists()
    captured = capsys.readouterr()
    assert captured.out.startswith(f"{cable_csv}: ") and f"wrote {figure}" in captured.err


def test_a_failing_command_leaves_none_of_its_outputs(tmp_path, capsys, cable_csv, monkeypatch):
    from contactlearn import pipeline
    from contactlearn.errors import FitError

    def fail_after_the_figures(*args, **kwargs):
        write_text_atomic(tmp_path / "plots" / "early.png", "x")
        raise FitError("late failure")

    monkeypatch.setattr(pipeline, "fit_task", fail_after_the_figures)
    assert (
        main(["fit", str(cable_csv), "-o", str(tmp_path / "m.json"), "--plot", str(tmp_path / "plots")]) == 1
    )
    assert one_line_error(capsys) == "error: late failure" and os.listdir(tmp_path) == []


def test_an_interrupt_before_the_outputs_are_in_place_says_nothing_was_written(tmp_path, capsys, cable_csv,
                                                                             monkeypatch):  # fmt: skip
    from contactlearn import pipeline

    def interrupted(*args, **kwargs):
        write_text_atomic(tmp_path / "a.txt", "a")
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "learn_segmentation", interrupted)
    assert main(["segment", str(cable_csv), "-o", str(tmp_path / "labels.csv")]) == 130
    assert one_line_error(capsys) == "error: interrupted, nothing written" and os.listdir(tmp_path) == []


def test_an_interrupt_while_the_outputs_are_renamed_says_they_were_written(tmp_path, capsys, cable_csv,
                                                                          monkeypatch):  # fmt: skip
    import signal

    from contactlearn import fileio

    real_replace = fileio.os.replace

    def replace_and_interrupt(src, dst):
        real_replace(src, dst)
        signal.raise_signal(signal.SIGINT)  # to this thread, handled before it returns

    monkeypatch.setattr(fileio.os, "replace", replace_and_interrupt)
    plot = tmp_path / "seg.png"
    assert main(["segment", str(cable_csv), "-o", str(tmp_path / "labels.csv"), "--plot", str(plot)]) == 130
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("error: interrupted after writing ") and "labels.csv" in line and "seg.png" in line
    assert sorted(os.listdir(tmp_path)) == ["labels.csv", "seg.png"]


def test_quiet_hides_information_but_not_results_and_verbose_is_accepted(tmp_path, capsys, cable_csv):
    assert main(["-q", "segment", str(cable_csv), "-o", str(tmp_path / "a.csv")]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and "3 modes" in quiet.out
    assert main(["segment", "-v", str(cable_csv), "-o", str(tmp_path / "b.csv")]) == 0
    assert "wrote" in capsys.readouterr().err


def test_a_python_warning_is_one_line_without_its_source(tmp_path, capsys, cable_csv, monkeypatch):
    from contactlearn import pipeline

    real = pipeline.learn_segmentation

    def noisy(*args, **kwargs):
        warnings.warn("something odd\nsecond line", RuntimeWarning, stacklevel=1)
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "learn_segmentation", noisy)
    assert main(["segment", str(cable_csv), "-o", str(tmp_path / "a.csv")]) == 0
    err = capsys.readouterr().err
    assert "warning: something odd\n" in err and "second line" not in err and "warnings.warn" not in err
    assert "RuntimeWarning" not in err and ".py:" not in err


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and capsys.readouterr().out == f"contactlearn {__version__}\n"


def _parsers():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return [("contactlearn", parser), *sub.choices.items()]


@pytest.mark.parametrize(("name", "parser"), _parsers(), ids=[name for name, _ in _parsers()])
def test_every_flag_has_help_and_help_shows_every_default(name, parser):
    text = parser.format_help()
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction)):
            continue
        assert action.help, f"{name} {action.option_strings or action.dest}: no help text"
        default = action.default
        if default not in (None, False, argparse.SUPPRESS, []) and action.option_strings:
            shown = f"(default: {default})"
            assert shown in " ".join(text.split()), f"{name} {action.option_strings}: {shown} not in --help"


def test_only_cli_common_writes_to_the_terminal():
    """What a command says goes through ``cli._common`` (logging: -v/-q, stderr vs stdout)."""
    import ast
    from pathlib import Path

    package = Path(main.__code__.co_filename).parents[1]
    found = []
    for path in sorted(package.rglob("*.py")):
        if path == package / "cli" / "_common.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            called = node.func if isinstance(node, ast.Call) else None
            printing = isinstance(called, ast.Name) and called.id == "print"
            stream = (isinstance(node, ast.Attribute) and node.attr in ("stdout", "stderr")
                      and isinstance(node.value, ast.Name) and node.value.id == "sys")  # fmt: skip
            if printing or stream:
                found.append(f"{path.relative_to(package)}:{node.lineno}")
    assert not found, f"writes to the terminal outside cli/_common.py: {found}"
