"""The reproducers of issue 15 for the command: bad paths and flags fail first, in one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from usarteam.cli import main


def _code(argv: list[str]) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse: a bad flag value
        return int(exc.code or 0)


def _one_line_error(capsys, argv: list[str], needle: str) -> str:
    assert _code(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert needle in err[0], err[0]
    assert "Traceback" not in err[0] and err[0].isprintable()
    return err[0]


@pytest.fixture()
def no_work(monkeypatch):
    """Any mission or training started is a test failure: checks must come first."""

    def refuse(*args, **kwargs):
        raise AssertionError("the work started before the outputs were checked")

    monkeypatch.setattr("usarteam.experiments.trial.run_trial", refuse)
    monkeypatch.setattr("usarteam.control.training.train", refuse)


def _bad_paths(tmp_path: Path) -> list[tuple[str, str]]:
    afile = tmp_path / "file.txt"
    afile.write_text("x")
    return [
        (str(tmp_path), "is a directory"),
        (str(afile / "x"), "is a file"),
        ("", "empty path"),
    ]


@pytest.mark.parametrize("flag", ["--json", "--map", "--timeline"])
def test_run_output_paths_fail_before_the_mission(tmp_path, capsys, no_work, flag) -> None:
    for path, needle in _bad_paths(tmp_path):
        suffix = ".json" if flag == "--json" else ".png"
        if needle == "is a file":
            path += suffix
        _one_line_error(capsys, ["run", "--mode", "frontier", flag, path], needle)
    wrong = "m.png" if flag == "--json" else "m.jpg"
    _one_line_error(capsys, ["run", flag, str(tmp_path / wrong)], "unsupported file type")


def test_scene_show_and_demo_paths(tmp_path, capsys, no_work) -> None:
    _one_line_error(
        capsys, ["scene", "show", "cluttered-96", "--out", str(tmp_path / "s.jpg")], "PNG"
    )
    _one_line_error(capsys, ["scene", "show", "cluttered-96", "--out", str(tmp_path)], "directory")
    afile = tmp_path / "f"
    afile.write_text("x")
    _one_line_error(capsys, ["demo", "--out", str(afile)], "not a folder")
    _one_line_error(capsys, ["demo", "--out", str(afile / "sub")], "is a file")
    assert not any(p.name.endswith(".tmp.png") for p in tmp_path.iterdir())


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--seed", "-1"], "argument --seed"),
        (["--area", "nan"], "argument --area"),
        (["--area", "inf"], "argument --area"),
        (["--area", "5"], "no scene can be generated"),
        (["--subscenes", "1000"], "argument --subscenes"),
        (["--subscenes", "60"], "no scene can be generated"),
        (["--robots", "500", "--area", "96"], "argument --robots"),
        (["--robots", "60", "--area", "96", "--subscenes", "1"], "start poses"),
        (["--team-sizes", "2", "0"], "argument --team-sizes"),
        (["--trials", "x"], "argument --trials"),
    ],
)
def test_train_flags_are_one_line(capsys, no_work, argv, needle) -> None:
    _one_line_error(capsys, ["train", *argv], needle)


def test_train_outputs_fail_before_training(tmp_path, capsys, no_work) -> None:
    _one_line_error(capsys, ["train", "--out", str(tmp_path)], "is a directory")
    _one_line_error(capsys, ["train", "--out", str(tmp_path / "m.pkl")], "unsupported file type")
    ok = str(tmp_path / "m.maxq.json")
    _one_line_error(capsys, ["train", "--out", ok, "--csv", str(tmp_path / "r.txt")], "--csv")
    _one_line_error(capsys, ["train", "--out", ok, "--png", str(tmp_path / "r.jpg")], "--png")
    _one_line_error(capsys, ["train", "--out", ok, "--png", str(tmp_path)], "directory")


def test_run_model_option(tmp_path, capsys) -> None:
    from usarteam.control.model import shipped_model_path

    _one_line_error(capsys, ["run", "--model", str(tmp_path / "absent.json")], "no such model file")
    _one_line_error(
        capsys,
        ["run", "--mode", "frontier", "--model", str(shipped_model_path())],
        "only --mode semi",
    )
    bad = tmp_path / "bad.maxq.json"
    bad.write_bytes(shipped_model_path().read_bytes()[:-10])
    _one_line_error(capsys, ["run", "--model", str(bad)], "truncated")
    own = tmp_path / "own.maxq.json"
    own.write_bytes(shipped_model_path().read_bytes())
    out = tmp_path / "m.json"
    argv = ["run", "--scenario", "cluttered-96", "--robots", "2", "--model", str(own)]
    assert main([*argv, "--json", str(out)]) == 0
    assert json.loads(out.read_text())["mode"] == "semi"


def test_run_takes_the_hierarchy_configuration_of_the_model(tmp_path, capsys) -> None:
    from usarteam.control.model import shipped_model_path

    paper = shipped_model_path("paper")
    # The paper model loads with the configuration it records; the same mission either way.
    outs = []
    for extra in (["--model", str(paper)], ["--hierarchy", "paper"]):
        out = tmp_path / f"m{len(outs)}.json"
        argv = ["run", "--scenario", "cluttered-96", "--robots", "2", *extra, "--json", str(out)]
        assert main(argv) == 0
        outs.append(json.loads(out.read_text()))
    assert outs[0] == outs[1]
    _one_line_error(
        capsys,
        ["run", "--model", str(paper), "--hierarchy", "shielded"],
        "trained with the 'paper' configuration",
    )
    _one_line_error(capsys, ["run", "--mode", "teleop", "--hierarchy", "paper"], "only --mode semi")


_TERM_DURING_WRITE = """
import os, signal, sys
import usarteam.files as files
real = files.os.fsync
def fsync_then_die(fd):
    os.kill(os.getpid(), signal.SIGTERM)
    real(fd)
files.os.fsync = fsync_then_die
from usarteam.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_while_writing_keeps_the_old_file_and_prints_one_line(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    out.write_text('{"old": true}\n')
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            _TERM_DURING_WRITE,
            "run",
            "--mode",
            "frontier",
            "--scenario",
            "cluttered-96",
            "--robots",
            "2",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 143, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == ["usarteam: terminated (SIGTERM); no output was left half-written"]
    assert out.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_model_config_reads_what_the_file_was_trained_with(tmp_path) -> None:
    from usarteam.control.hierarchy import PAPER_CONFIG, SHIELDED_CONFIG, build_hierarchy
    from usarteam.control.model import model_config, shipped_model_path
    from usarteam.maxq import MaxQTables
    from usarteam.maxq.checkpoint import save_tables
    from usarteam.maxq.errors import CheckpointError

    assert model_config(shipped_model_path("shielded")) == SHIELDED_CONFIG
    assert model_config(shipped_model_path("paper")) == PAPER_CONFIG
    bare = save_tables(tmp_path / "bare.maxq.json", MaxQTables(build_hierarchy()), metadata={})
    with pytest.raises(CheckpointError, match="records no hierarchy configuration"):
        model_config(bare)
