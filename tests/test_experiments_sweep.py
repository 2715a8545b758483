"""Sweeps: same records with 1 or 2 workers and on Ray, resume after a kill, no mixing."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from usarteam.experiments.design import Design, TrialSpec
from usarteam.experiments.records import TrialRecord
from usarteam.experiments.sweep import (
    ResultsStore,
    StoreError,
    SweepError,
    _locked,
    results_path,
    run_sweep,
)

# Tiny trials: the cluttered 96 m2 scene, 1-2 robots, 20 s of mission time.
TINY_SPECS = [
    ("frontier", 1, 11, 5),
    ("frontier", 2, 12, 6),
    ("semi", 1, 11, 7),
    ("semi", 2, 12, 8),
]


def tiny_design(seed_offset: int = 0, n: int = len(TINY_SPECS)) -> Design:
    trials = tuple(
        TrialSpec(
            experiment="tiny",
            key=f"{mode}/{robots}/{layout}",
            mode=mode,
            robots=robots,
            scene="cluttered-96",
            scene_seed=layout,
            seed=seed + seed_offset,
            max_time_s=20.0,
        )
        for mode, robots, layout, seed in TINY_SPECS[:n]
    )
    return Design("tiny", {"seed_offset": seed_offset}, trials)


def _lines(path: Path) -> list[str]:
    return sorted(path.read_text().splitlines())


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> list[str]:
    out = tmp_path_factory.mktemp("ref")
    result = run_sweep(tiny_design(), out, workers=1, progress=False)
    assert result.ran == len(TINY_SPECS) and result.skipped == 0
    assert [r.key for r in result.records] == [t.key for t in tiny_design().trials]
    return _lines(result.path)


def test_records_are_whole_trial_records(reference) -> None:
    recs = [TrialRecord.from_json_line(line) for line in reference]
    assert {r.experiment for r in recs} == {"tiny"}
    assert {r.fingerprint for r in recs} == {tiny_design().fingerprint}
    for r in recs:
        assert r.metrics["exploration_time_s"] < 30.0  # cut off after the primitive in flight
        assert r.metrics["robots"] == r.robots
        assert "help_wait_mean_s" in r.metrics and "help_queue_max" in r.metrics
    semi = [r for r in recs if r.mode == "semi"]
    assert all(r.metrics["help_served"] + r.metrics["help_unserved"] >= 0 for r in semi)


def test_two_workers_give_the_same_records(tmp_path: Path, reference) -> None:
    timed: list[str] = []
    result = run_sweep(
        tiny_design(),
        tmp_path,
        workers=2,
        progress=False,
        on_timing=lambda key, wall_s, cpu_s: timed.append(key) if wall_s > 0 else None,
    )
    assert result.ran == len(TINY_SPECS)
    assert _lines(result.path) == reference
    assert sorted(timed) == sorted(t.key for t in tiny_design().trials)
    assert set(result.trial_cpu_s) == set(timed)


def test_ray_gives_the_same_records(tmp_path: Path, reference) -> None:
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        # the frontier and the semi trials of 2 robots: Ray's start-up is the cost here
        design = tiny_design()
        design = Design("tiny", design.config, design.trials[1::2], design.fingerprint)
        result = run_sweep(design, tmp_path, workers=2, backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert result.ran == 2
    keys = {t.key for t in design.trials}
    assert _lines(result.path) == [r for r in reference if json.loads(r)["key"] in keys]


def test_a_rerun_skips_stored_trials(tmp_path: Path, reference) -> None:
    first = run_sweep(tiny_design(n=2), tmp_path, workers=1, progress=False)
    assert first.ran == 2
    # same design, two more trials: a different configuration, so a different fingerprint
    with pytest.raises(StoreError, match="another configuration"):
        run_sweep(tiny_design(), tmp_path, workers=1, progress=False)
    again = run_sweep(tiny_design(n=2), tmp_path, workers=1, progress=False)
    assert (again.ran, again.skipped) == (0, 2)
    assert len(results_path(tmp_path, "tiny").read_text().splitlines()) == 2


def test_a_store_of_another_configuration_is_refused(tmp_path: Path) -> None:
    run_sweep(tiny_design(n=1), tmp_path, workers=1, progress=False)
    path = results_path(tmp_path, "tiny")
    before = path.read_bytes()
    with pytest.raises(StoreError) as err:
        run_sweep(tiny_design(seed_offset=100, n=1), tmp_path, workers=1, progress=False)
    msg = str(err.value)
    assert "\n" not in msg and str(path) in msg and "use another --out" in msg
    assert path.read_bytes() == before  # nothing written, nothing lost


def test_a_cut_short_last_line_is_dropped_and_its_trial_rerun(tmp_path: Path, reference) -> None:
    path = results_path(tmp_path, "tiny")
    path.parent.mkdir(parents=True)
    whole = [line for line in reference if '"frontier/1/11"' in line or '"semi/1/11"' in line]
    cut = next(line for line in reference if '"semi/2/12"' in line)
    path.write_text("\n".join(whole) + "\n" + cut[: len(cut) // 2])
    store = ResultsStore(path, tiny_design().fingerprint)
    assert store.dropped_partial and len(store) == 2
    assert path.read_text() == "\n".join(whole) + "\n"  # truncated to the last whole line
    result = run_sweep(tiny_design(), tmp_path, workers=1, progress=False)
    assert (result.skipped, result.ran) == (2, 2)
    assert _lines(path) == reference


def test_a_last_record_missing_only_its_newline_is_kept(tmp_path: Path, reference) -> None:
    path = results_path(tmp_path, "tiny")
    path.parent.mkdir(parents=True)
    path.write_text("\n".join(reference))  # no final newline
    store = ResultsStore(path, tiny_design().fingerprint)
    assert not store.dropped_partial and len(store) == len(reference)
    assert path.read_text().endswith("\n")


def test_a_bad_line_inside_the_store_names_file_and_line(tmp_path: Path, reference) -> None:
    path = results_path(tmp_path, "tiny")
    path.parent.mkdir(parents=True)
    path.write_text(reference[0] + "\n{not json\n" + reference[1] + "\n")
    with pytest.raises(StoreError, match=r"tiny\.jsonl:2: not a JSON line"):
        ResultsStore(path, tiny_design().fingerprint)
    dup = reference[0] + "\n" + reference[0] + "\n"
    path.write_text(dup)
    with pytest.raises(StoreError, match="stored twice"):
        ResultsStore(path, tiny_design().fingerprint)


def test_a_second_sweep_on_the_same_store_stops(tmp_path: Path) -> None:
    path = results_path(tmp_path, "tiny")
    with _locked(path), pytest.raises(StoreError, match="in use by another sweep"):
        run_sweep(tiny_design(n=1), tmp_path, workers=1, progress=False)


_CHILD = """
import sys
sys.path.insert(0, {tests!r})
from test_experiments_sweep import tiny_design
from usarteam.experiments.sweep import run_sweep
if __name__ == "__main__":
    run_sweep(tiny_design(), {out!r}, workers={workers}, progress=False)
"""


@pytest.mark.parametrize(("sig", "workers"), [(signal.SIGKILL, 1), (signal.SIGTERM, 2)])
def test_a_killed_sweep_resumes_without_redoing_or_duplicating(
    tmp_path: Path, reference, sig, workers
) -> None:
    path = results_path(tmp_path, "tiny")
    script = tmp_path / "child.py"
    script.write_text(
        _CHILD.format(tests=str(Path(__file__).parent), out=str(tmp_path), workers=workers)
    )
    child = subprocess.Popen(
        [sys.executable, str(script)], env={**os.environ}, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if path.exists() and path.read_text().count("\n") >= 1:
                break
            if child.poll() is not None:
                break
            time.sleep(0.05)
        child.send_signal(sig)
        # SIGTERM: the sweep stops its workers and exits at once, it does not finish the run
        child.wait(timeout=60)
    finally:
        child.kill()
        child.wait()
    kept = path.read_text().count("\n")
    assert 1 <= kept <= len(TINY_SPECS)
    stored_keys = [json.loads(line)["key"] for line in path.read_text().splitlines() if line]
    result = run_sweep(tiny_design(), tmp_path, workers=1, progress=False)
    assert result.skipped == len(set(stored_keys)) and result.ran == len(TINY_SPECS) - kept
    assert _lines(path) == reference  # every trial once, as a clean run has it


def test_a_failing_trial_is_one_line_and_the_others_are_kept(tmp_path: Path, reference) -> None:
    good = tiny_design(n=1).trials[0]
    bad = TrialSpec("tiny", "warp/1", "warp", 1, "cluttered-96", 11, 1, max_time_s=20.0)
    design = Design("tiny", {"broken": True}, (good, bad))
    for _ in range(2):  # the rerun skips the stored trial and retries the failed one
        with pytest.raises(SweepError) as err:
            run_sweep(design, tmp_path, workers=1, progress=False)
        msg = str(err.value)
        assert "\n" not in msg and "1 of" in msg and "warp/1: ValueError: unknown mode" in msg
        lines = results_path(tmp_path, "tiny").read_text().splitlines()
        assert [json.loads(line)["key"] for line in lines] == [good.key]
