"""`usarteam compile`: the kernels compiled ahead of first use, job by job, errors in one line."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from usarteam import jit, precompile
from usarteam.precompile import JOBS, JobResult


def test_unknown_jobs_and_bad_worker_counts_are_refused() -> None:
    with pytest.raises(ValueError, match=r"unknown job 'nope' \(known: scenes, world"):
        precompile.precompile(["world", "nope"])
    for workers in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="workers must be a positive int"):
            precompile.precompile(["world"], workers=workers)  # type: ignore[arg-type]


def test_with_numba_off_there_is_nothing_to_run() -> None:
    with jit.numpy_only():
        assert precompile.precompile() == []


def test_a_failing_job_is_one_line_with_its_cpu_time(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken() -> None:
        raise RuntimeError("no scene here")

    monkeypatch.setitem(JOBS, "broken", broken)
    result = precompile._run_job("broken")
    assert result.name == "broken" and result.cpu_s >= 0.0
    assert result.error == "RuntimeError: no scene here"
    ok = precompile._run_job("ridged-scenes")
    assert ok == JobResult("ridged-scenes", ok.cpu_s) and ok.error is None


@pytest.mark.skipif(not jit.enabled(), reason="numba is off")
def test_the_command_runs_a_job_in_a_child_process_and_reports_it() -> None:
    env = dict(os.environ)
    run = subprocess.run(
        [sys.executable, "-m", "usarteam.cli", "compile", "--job", "ridged-scenes"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].startswith("ridged-scenes: ") and lines[0].endswith(" s CPU")
    assert lines[-1].startswith("kernels compiled and cached in ")
    off = subprocess.run(
        [sys.executable, "-m", "usarteam.cli", "compile"],
        capture_output=True,
        text=True,
        env={**env, "USARTEAM_NUMBA": "0"},
        timeout=60,
    )
    assert off.returncode == 0 and off.stdout.startswith("numba is off")
