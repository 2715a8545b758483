"""The examples run (with small arguments) and print what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

CASES = {
    "random_policy.py": (["--robots", "2", "--steps", "40"], ["coverage", "env steps/s"]),
    "tabular_q.py": (["--episodes", "2", "--steps", "40"], ["greedy Q", "states in the table"]),
    "env_speed.py": (
        ["--advances", "20", "--resets", "1"],
        ["raw+plan", "env (PettingZoo)", "env (Gymnasium)", "fresh layout"],
    ),
    "maxq_controller.py": (
        ["--scenario", "cluttered-96", "--robots", "2", "--steps", "60"],
        ["MAXQ (shipped)", "nearest frontier"],
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs(name: str) -> None:
    args, expected = CASES[name]
    out = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    for text in expected:
        assert text in out.stdout, out.stdout
