"""Sweeps: run an experiment's trials in parallel and lose nothing.

Trials are independent, so a sweep sends them to a local process pool (default) or to Ray
(``backend="ray"``, the ``ray`` extra) and appends each finished trial at once to the
experiment's results store, ``OUT/results/<experiment>.jsonl``: one :class:`TrialRecord` per
line, written by the parent process only, flushed and fsynced before the next one.

* **Resume.** A rerun reads the store first and runs only the trials whose key is not there:
  a sweep killed at any point loses at most the trials that were running, and never writes
  a trial twice. A last line cut short by the kill is dropped (the file is truncated to the
  last whole line) and its trial is run again; a bad line anywhere else is an error naming
  the file and line.
* **No mixing.** Every record carries the design's fingerprint (configuration, trial list,
  package version, digest of the mission code and the shipped model). A store holding
  records of another fingerprint is refused with one line; use another ``--out`` or remove
  the file.
* **Determinism.** A trial's result depends only on its :class:`TrialSpec` (its own seed),
  so 1 or N workers, local or Ray, give the same records (in completion order in the file;
  sort by key to compare).
* **One writer.** The store is locked (``fcntl.flock`` on ``.<store>.lock``) while a sweep
  runs: a second sweep on the same store stops with one line instead of interleaving.
"""

from __future__ import annotations

import concurrent.futures as cf
import fcntl
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from usarteam.experiments.design import Design, TrialSpec, experiment_scene
from usarteam.experiments.records import RecordError, TrialRecord

__all__ = [
    "BACKENDS",
    "ResultsStore",
    "StoreError",
    "SweepError",
    "SweepResult",
    "results_path",
    "run_spec",
    "run_sweep",
]

BACKENDS = ("local", "ray")
"""Where trials run: a local process pool, or Ray (a local instance or a cluster)."""

Backend = Literal["local", "ray"]


class StoreError(ValueError):
    """A results store that cannot be used as it is (the message names the file)."""


class SweepError(RuntimeError):
    """Trials that failed (the others are stored; a rerun retries the failed ones)."""


def results_path(out_dir: str | Path, experiment: str) -> Path:
    """The results store of ``experiment`` under ``out_dir``: ``OUT/results/<name>.jsonl``."""
    return Path(out_dir) / "results" / f"{experiment}.jsonl"


# ---------------------------------------------------------------------------- the store


class ResultsStore:
    """Append-only JSON-lines store of one experiment's :class:`TrialRecord`.

    Args:
        path: The ``.jsonl`` file (created with its folders when missing).
        fingerprint: The design's fingerprint: every record in the file must carry it.

    Raises:
        StoreError: A bad line (not the last), a record of another experiment configuration,
            or a duplicate key.
    """

    def __init__(self, path: str | Path, fingerprint: str) -> None:
        self.path = Path(path)
        self.fingerprint = fingerprint
        self.records: dict[str, TrialRecord] = {}
        """The stored records by key."""
        self.dropped_partial = False
        """Whether a cut-short last line was dropped when the store was opened."""
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        tail = lines.pop()  # what follows the last newline: empty for a whole file
        for n, raw in enumerate(lines, start=1):
            if raw.strip():
                self._add(self._parse(raw, n), n)
        if not tail:
            return
        # Written without its newline: the sweep was killed while appending this record.
        n = len(lines) + 1
        try:
            rec = self._parse(tail, n)
        except StoreError:
            rec = None
        if rec is not None and rec.key not in self.records:
            self._add(rec, n)  # the whole record made it, only its newline did not
            with open(self.path, "ab") as fh:
                fh.write(b"\n")
                fh.flush()
                os.fsync(fh.fileno())
            return
        with open(self.path, "r+b") as fh:
            fh.truncate(len(data) - len(tail))
            fh.flush()
            os.fsync(fh.fileno())
        self.dropped_partial = True

    def _parse(self, raw: bytes, n: int) -> TrialRecord:
        where = f"{self.path}:{n}"
        try:
            return TrialRecord.from_json_line(raw.decode("utf-8"), where=where)
        except UnicodeDecodeError:
            raise StoreError(f"{where}: not UTF-8 text") from None
        except RecordError as exc:
            raise StoreError(str(exc)) from None

    def _add(self, rec: TrialRecord, n: int) -> None:
        if rec.fingerprint != self.fingerprint:
            raise StoreError(
                f"{self.path}:{n} holds results of another configuration (fingerprint "
                f"{rec.fingerprint}, this run's is {self.fingerprint}): use another --out "
                "or remove the file"
            )
        if rec.key in self.records:
            raise StoreError(f"{self.path}:{n}: trial {rec.key!r} is stored twice")
        self.records[rec.key] = rec

    def __contains__(self, key: str) -> bool:
        return key in self.records

    def __len__(self) -> int:
        return len(self.records)

    def append(self, rec: TrialRecord) -> None:
        """Append one record: written, flushed and fsynced before returning.

        Raises:
            StoreError: Another fingerprint, or a key already stored.
        """
        if rec.fingerprint != self.fingerprint:
            raise StoreError(
                f"{self.path}: record {rec.key!r} has fingerprint {rec.fingerprint}, the store "
                f"{self.fingerprint}"
            )
        if rec.key in self.records:
            raise StoreError(f"{self.path}: trial {rec.key!r} is already stored")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        line = rec.to_json_line() + "\n"
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(line)
            fh.flush()
            os.fsync(fh.fileno())
        self.records[rec.key] = rec


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = path.with_name(f".{path.name}.lock")
    fh = open(lock, "a")  # noqa: SIM115 - held for the whole sweep
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreError(
                f"{path} is in use by another sweep (lock {lock}); wait for it or use another --out"
            ) from None
        yield
    finally:
        fh.close()


# ---------------------------------------------------------------------------- one trial


def run_spec(spec: TrialSpec, fingerprint: str) -> str:
    """Run one trial and return its :class:`TrialRecord` as a JSON line.

    The function every worker runs (local pool or Ray): it depends on ``spec`` only.
    Participants' trials use ``profile.at_trial(order)`` through ``make_operator``; other
    modes the controller and operator of :func:`~usarteam.experiments.trial.make_controller`.
    """
    from usarteam.control.mission import MissionConfig
    from usarteam.experiments.trial import make_controller, run_trial

    scene = experiment_scene(spec.scene, spec.scene_seed)
    controller, operator = make_controller(spec.mode)
    profile: dict = {}
    if spec.profile is not None:
        from usarteam.operators import make_operator

        at = spec.profile.at_trial(spec.order)
        operator = make_operator(spec.mode, at)
        profile = dict(at.to_dict())
    config = MissionConfig(
        max_time_s=spec.max_time_s,
        record_trails=False,
        teleoperation=spec.mode == "teleop",
    )
    trial = run_trial(
        scene,
        spec.robots,
        spec.mode,
        spec.seed,
        controller=controller,
        operator=operator,
        config=config,
    )
    rec = TrialRecord(
        experiment=spec.experiment,
        key=spec.key,
        fingerprint=fingerprint,
        source="simulated",
        participant=spec.participant,
        mode=spec.mode,
        robots=int(spec.robots),
        scene=spec.scene,
        scene_seed=None if spec.scene_seed is None else int(spec.scene_seed),
        seed=int(spec.seed),
        order=int(spec.order),
        metrics=trial.metrics.to_dict(),
        operator=profile,
    )
    return rec.to_json_line()


def _run_timed(spec: TrialSpec, fingerprint: str) -> tuple[str, tuple[float, float]]:
    # What the workers run: the record and the trial's wall and CPU seconds (kept out of the
    # record, which depends on the spec only).
    t0, c0 = time.perf_counter(), time.process_time()
    line = run_spec(spec, fingerprint)
    return line, (time.perf_counter() - t0, time.process_time() - c0)


# ---------------------------------------------------------------------------- sweeping


@dataclass
class SweepResult:
    """What a sweep did."""

    path: Path
    """The results store."""
    total: int
    """Trials in the design."""
    skipped: int
    """Trials already stored (resumed)."""
    ran: int
    """Trials run and stored now."""
    wall_s: float
    """Wall time of the sweep."""
    records: list[TrialRecord] = field(default_factory=list)
    """Every record of the design, in the design's order."""
    dropped_partial: bool = False
    """Whether a cut-short last line was dropped from the store."""
    trial_wall_s: dict[str, float] = field(default_factory=dict)
    """Wall time of each trial run now, by key (in its worker; not in the records)."""
    trial_cpu_s: dict[str, float] = field(default_factory=dict)
    """CPU time of each trial run now, by key (its worker process's; on a shared machine
    the steadier measure of the work)."""


def _ordered(pending: Iterable[TrialSpec]) -> list[TrialSpec]:
    # Longest first (a better packing of the workers); ties keep the design order.
    return sorted(pending, key=lambda t: -t.cost())


_Outcome = tuple[str, tuple[float, float]] | BaseException


def _iter_local(
    pending: list[TrialSpec], fingerprint: str, workers: int
) -> Iterator[tuple[TrialSpec, _Outcome]]:
    if workers == 1:
        for spec in pending:
            try:
                yield spec, _run_timed(spec, fingerprint)
            except Exception as exc:
                yield spec, exc
        return
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    ctx = multiprocessing.get_context(method)
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    finished = False
    try:
        futures = {pool.submit(_run_timed, spec, fingerprint): spec for spec in pending}
        for fut in cf.as_completed(futures):
            spec = futures[fut]
            try:
                yield spec, fut.result()
            except Exception as exc:
                yield spec, exc
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            # Interrupted (Ctrl-C, SIGTERM, an error in the caller): stop the running trials
            # now rather than let them finish for nobody; stored records are already safe.
            procs = list((getattr(pool, "_processes", None) or {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=5)


def _iter_ray(
    pending: list[TrialSpec], fingerprint: str, workers: int, address: str | None
) -> Iterator[tuple[TrialSpec, _Outcome]]:
    try:
        import ray
    except ImportError:
        raise SweepError("--backend ray needs Ray: pip install 'usarteam[ray]'") from None
    started = False
    if not ray.is_initialized():
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        except Exception as exc:
            where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            raise SweepError(f"cannot start {where}: {type(exc).__name__}: {first}") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(_run_timed)
        refs = {remote.remote(spec, fingerprint): spec for spec in pending}
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                spec = refs[ref]
                try:
                    yield spec, ray.get(ref)
                except Exception as exc:
                    yield spec, exc
        refs.clear()
    finally:
        if started:
            ray.shutdown()


def run_sweep(
    design: Design,
    out_dir: str | Path,
    *,
    workers: int = 1,
    backend: Backend = "local",
    address: str | None = None,
    progress: bool = True,
    on_record: Callable[[TrialRecord], None] | None = None,
    on_timing: Callable[[str, float, float], None] | None = None,
) -> SweepResult:
    """Run every trial of ``design`` not yet in its results store, appending each at once.

    Args:
        design: The experiment's design.
        out_dir: Output folder; the store is ``OUT/results/<experiment>.jsonl``.
        workers: Local processes (``1``: in this process), or Ray CPUs for a local Ray.
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``"auto"``, ``"ray://host:10001"``); default: a local
            Ray instance of ``workers`` CPUs, unless Ray is already initialised.
        progress: Show a rich progress bar (trials done, time left).
        on_record: Called with each record stored (in completion order).
        on_timing: Called with ``(key, wall_s, cpu_s)`` of each trial stored.

    Returns:
        What was run and every record of the design.

    Raises:
        ValueError: Bad ``workers`` or ``backend``.
        StoreError: The store holds another configuration's results or a bad line.
        SweepError: Some trials failed (the rest are stored; a rerun retries the failed).
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    path = results_path(out_dir, design.experiment)
    t0 = time.perf_counter()
    with _locked(path):
        store = ResultsStore(path, design.fingerprint)
        pending = _ordered(t for t in design.trials if t.key not in store)
        skipped = len(design.trials) - len(pending)
        failures: list[tuple[str, BaseException]] = []
        walls: dict[str, float] = {}
        cpus: dict[str, float] = {}
        ran = 0
        if pending:
            if backend == "ray":
                stream = _iter_ray(pending, design.fingerprint, workers, address)
            else:
                stream = _iter_local(pending, design.fingerprint, min(workers, len(pending)))
            with (
                _terminate_as_interrupt(),
                closing(stream),
                _progress(design.experiment, len(design.trials), skipped, progress) as advance,
            ):
                for spec, result in stream:
                    if isinstance(result, BaseException):
                        failures.append((spec.key, result))
                    else:
                        line, (walls[spec.key], cpus[spec.key]) = result
                        rec = TrialRecord.from_json_line(line, where=spec.key)
                        store.append(rec)
                        ran += 1
                        if on_record is not None:
                            on_record(rec)
                        if on_timing is not None:
                            on_timing(spec.key, walls[spec.key], cpus[spec.key])
                    advance()
        records = [store.records[t.key] for t in design.trials if t.key in store]
    if failures:
        key, exc = failures[0]
        cause = getattr(exc, "cause", None) or exc  # Ray wraps the trial's exception
        text = str(cause).strip().splitlines()
        raise SweepError(
            f"{len(failures)} of {len(pending)} trials failed (stored the others in {path}; "
            f"a rerun retries the failed ones); first {key}: {type(cause).__name__}: "
            f"{text[0] if text else ''}"
        )
    return SweepResult(
        path=path,
        total=len(design.trials),
        skipped=skipped,
        ran=ran,
        wall_s=time.perf_counter() - t0,
        records=records,
        dropped_partial=store.dropped_partial,
        trial_wall_s=walls,
        trial_cpu_s=cpus,
    )


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM ends the sweep like Ctrl-C: workers stopped, the store left whole."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def _raise(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, _raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _progress(name: str, total: int, done: int, enabled: bool) -> Iterator[Callable[[], None]]:
    if not enabled:
        yield lambda: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("trials"),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
    ) as bar:
        task = bar.add_task(name, total=total, completed=done)
        yield lambda: bar.advance(task)
