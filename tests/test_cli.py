"""The ``usarteam`` command: outputs and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from usarteam.cli import main

REQUIRED_FIELDS = {
    "coverage_pct",
    "victims_found_pct",
    "false_tags",
    "collisions",
    "exploration_time_s",
    "operator_control_time_s",
    "interaction_effort",
    "help_requests",
    "primitives",
    "robots",
    "scene",
}


def test_scene_show_writes_scene_and_camera_png(tmp_path: Path, capsys) -> None:
    out = tmp_path / "s.png"
    assert main(["scene", "show", "cluttered-96", "--seed", "3", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cam = tmp_path / "s-camera.png"
    assert cam.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "wrote" in capsys.readouterr().out


def test_run_frontier_writes_metrics_json(tmp_path: Path, capsys) -> None:
    out = tmp_path / "m.json"
    code = main(
        [
            "run",
            "--scenario",
            "cluttered-96",
            "--robots",
            "2",
            "--mode",
            "frontier",
            "--seed",
            "1",
            "--json",
            str(out),
            "--map",
            str(tmp_path / "map.png"),
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert data.keys() >= REQUIRED_FIELDS
    assert data["robots"] == 2 and data["scene"] == "cluttered-96"
    assert data["coverage_pct"] > 90
    assert (tmp_path / "map.png").stat().st_size > 1000
    summary = capsys.readouterr().out.splitlines()[0]
    assert "coverage" in summary and "cluttered-96" in summary


def test_bad_scenario_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ncell_size_m: [1, 2\n")
    proc = subprocess.run(
        [sys.executable, "-m", "usarteam.cli", "run", "--scenario", str(bad), "--mode", "frontier"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "bad.yaml" in lines[0] and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--scenario", "no-such-scene"], "no-such-scene"),
        (
            ["run", "--scenario", "cluttered-96", "--robots", "90", "--mode", "frontier"],
            "--robots 90",
        ),
        (["train", "--trials", "0"], "argument --trials: expected a number of trials"),
        (["train", "--team-sizes", "5", "0"], "argument --team-sizes: expected a team size"),
    ],
)
def test_user_errors_exit_2_with_one_line(argv, needle, capsys) -> None:
    try:
        code = main(argv)
    except SystemExit as exc:  # a bad flag value: argparse's exit, one line all the same
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_bad_flag_value_is_reported_by_argparse(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "--robots", "-3"])
    assert exc.value.code == 2
    assert "--robots" in capsys.readouterr().err


def test_demo_runs_the_maxq_mission(tmp_path: Path, capsys) -> None:
    assert (
        main(["demo", "--out", str(tmp_path), "--scenario", "cluttered-96", "--robots", "3"]) == 0
    )
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["mode"] == "semi" and data["robots"] == 3
    for name in ("map.png", "timeline.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    out = capsys.readouterr().out
    assert "semi" in out and str(tmp_path / "timeline.png") in out
