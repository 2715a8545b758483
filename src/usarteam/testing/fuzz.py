"""Fuzzing the inputs a user can hand in: scenario files, CLI argument lists, model files
(valid checksum, malformed payload) and env state files.

Each ``*_case(rng, ...)`` makes one input from a seeded :class:`numpy.random.Generator`
(mutations of valid inputs: structural edits with "interesting" values, and byte-level damage),
feeds it to the code under test and classifies what happened as one :data:`OUTCOMES`:

- ``ok``: a valid input that was used, and the result matches the input (the oracle of each
  kind below);
- ``error``: the part's documented error (:class:`usarteam.scene.ScenarioError`,
  :class:`usarteam.maxq.CheckpointError`, :class:`usarteam.envs.StateFileError`, the
  command's exit status 2) with a one-line printable message;
- ``other exception``: any other exception, or a documented error whose message is not one
  short printable line (a crash, in the user's eyes);
- ``hang``: the case ran past its time limit (:class:`CaseTimeout`: 20 s of CPU time or
  300 s of wall time by default);
- ``silently wrong``: the input was accepted but what came out differs from what went in.

The oracles of "silently wrong": a scenario file that loads gives a scene with exactly the
file's counts (sub-scenes, victims, distractors, starts, objects), shape, seed and name, and
no two victims share a cell; a command that reaches its work has only writable output paths
and in-range values; a model file that loads saves back to the same payload (no entry
dropped, coerced or merged); a state file that is restored reads back as the same state and
the env then steps.

``benchmarks/fuzz.py`` runs many cases per kind and prints the counts; the test suite runs a
bounded number through hypothesis (``tests/test_fuzz.py``).
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import itertools
import json
import math
import signal
import threading
import zipfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "KINDS",
    "OUTCOMES",
    "CaseTimeout",
    "Fixtures",
    "checkpoint_case",
    "cli_case",
    "run_case",
    "scenario_case",
    "state_case",
    "time_limit",
]

OUTCOMES = ("ok", "error", "other exception", "hang", "silently wrong")
"""The outcome classes, in print order."""
KINDS = ("scenario", "cli", "checkpoint", "state")
"""The input kinds."""


class CaseTimeout(BaseException):
    """A case ran past its time limit (a BaseException: user code must not swallow it)."""


@contextlib.contextmanager
def time_limit(cpu_s: float, wall_s: float | None = None) -> Iterator[None]:
    """Raise :class:`CaseTimeout` after ``cpu_s`` seconds of this process's CPU time, or
    ``wall_s`` of wall-clock time (default ``15 * cpu_s``), whichever comes first.

    CPU time, because on a machine shared by many jobs a case that needs one CPU second can
    take tens of wall seconds; the wall-clock limit still catches a case blocked without
    using the CPU. Main thread only (else no limit).
    """
    if cpu_s <= 0 or threading.current_thread() is not threading.main_thread():
        yield
        return
    wall = 15 * cpu_s if wall_s is None else wall_s

    def fire(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"over {cpu_s} s of CPU or {wall} s of wall time")

    old_prof = signal.signal(signal.SIGPROF, fire)
    old_alrm = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_PROF, cpu_s)
    signal.setitimer(signal.ITIMER_REAL, wall)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGPROF, old_prof)
        signal.signal(signal.SIGALRM, old_alrm)


def _one_line(msg: str, limit: int = 400) -> bool:
    return "\n" not in msg and msg.isprintable() and 0 < len(msg) <= limit


# --- interesting values ---------------------------------------------------------------------


def _nested(depth: int) -> Any:
    out: Any = 0
    for _ in range(depth):
        out = [out]
    return out


def _interesting(rng: np.random.Generator) -> Any:
    """A value that tends to break parsers and validators."""
    choices: list[Callable[[], Any]] = [
        lambda: -1,
        lambda: 0,
        lambda: 1,
        lambda: 2,
        lambda: 7,
        lambda: 255,
        lambda: 10**6,
        lambda: 2**31,
        lambda: 2**63,
        lambda: 10**30,
        lambda: -(2**63) - 1,
        lambda: True,
        lambda: False,
        lambda: None,
        lambda: 0.5,
        lambda: -0.0,
        lambda: 1e308,
        lambda: float("nan"),
        lambda: float("inf"),
        lambda: float("-inf"),
        lambda: "",
        lambda: "x",
        lambda: "E",
        lambda: "wood",
        lambda: "a\nb",
        lambda: "\x1b[31mred\x1b[0m",
        lambda: "\x00",
        lambda: "é" * 50,
        lambda: "x" * 5000,
        lambda: [],
        lambda: {},
        lambda: [1, 2],
        lambda: [0.5, 0.6],
        lambda: {"row": 1, "col": 1},
        lambda: _nested(int(rng.integers(5, 60))),
        lambda: list(range(int(rng.integers(1, 300)))),
        lambda: int(rng.integers(-5, 50)),
        lambda: float(rng.normal() * 10),
    ]
    return choices[int(rng.integers(len(choices)))]()


def _paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every path into nested dicts/lists (bounded)."""
    out = [prefix]
    todo = [(data, prefix)]
    while todo and len(out) < 20_000:
        d, p = todo.pop()
        if isinstance(d, dict):
            for k, v in d.items():
                out.append((*p, k))
                todo.append((v, (*p, k)))
        elif isinstance(d, list):
            for i, v in enumerate(d):
                out.append((*p, i))
                todo.append((v, (*p, i)))
    return out


def _get(data: Any, path: Sequence[Any]) -> Any:
    for p in path:
        data = data[p]
    return data


def _mutate(data: Any, rng: np.random.Generator, n: int) -> Any:
    """``n`` structural edits: replace, delete, add, duplicate or swap entries."""
    data = copy.deepcopy(data)
    for _ in range(n):
        paths = _paths(data)
        path = paths[int(rng.integers(len(paths)))]
        if not path:
            if rng.random() < 0.1:
                data = _interesting(rng)
            continue
        parent = _get(data, path[:-1])
        key = path[-1]
        op = rng.random()
        if op < 0.55:
            parent[key] = _interesting(rng)
        elif op < 0.7:
            del parent[key]
        elif op < 0.8:
            if isinstance(parent, dict):
                parent[f"extra{int(rng.integers(100))}"] = _interesting(rng)
            else:
                parent.insert(int(key), _interesting(rng))
        elif op < 0.9:
            if isinstance(parent, list):
                parent.append(copy.deepcopy(parent[key]))
            else:
                parent[key] = copy.deepcopy(parent[key])
        else:
            value = parent[key]
            if isinstance(value, int | float) and not isinstance(value, bool):
                parent[key] = type(value)(value + int(rng.integers(-3, 4)))
            elif isinstance(value, list) and value:
                parent[key] = [value[int(rng.integers(len(value)))] for _ in range(len(value))]
            else:
                parent[key] = _interesting(rng)
        if not isinstance(data, dict | list):
            break
    return data


def _nudge(data: Any, rng: np.random.Generator) -> Any:
    """Small numeric changes (a valid file often stays valid): one or two numbers +-1."""
    data = copy.deepcopy(data)
    for _ in range(int(rng.integers(1, 3))):
        paths = [
            p
            for p in _paths(data)
            if p and isinstance(_get(data, p), int) and not isinstance(_get(data, p), bool)
        ]
        if not paths:
            break
        path = paths[int(rng.integers(len(paths)))]
        parent = _get(data, path[:-1])
        parent[path[-1]] += int(rng.choice([-1, 1]))
    return data


def _damage(raw: bytes, rng: np.random.Generator) -> bytes:
    """Byte-level damage: flips, cuts, insertions."""
    b = bytearray(raw)
    for _ in range(int(rng.integers(1, 4))):
        op = rng.random()
        if not b:
            b.extend(rng.bytes(int(rng.integers(1, 20))))
        elif op < 0.4:
            i = int(rng.integers(len(b)))
            b[i] ^= 1 << int(rng.integers(8))
        elif op < 0.6:
            del b[int(rng.integers(len(b))) :]
        elif op < 0.8:
            i = int(rng.integers(len(b) + 1))
            b[i:i] = rng.bytes(int(rng.integers(1, 16)))
        else:
            i = int(rng.integers(len(b)))
            del b[i : i + int(rng.integers(1, 64))]
    return bytes(b)


# --- fixtures -------------------------------------------------------------------------------


class Fixtures:
    """Valid inputs to mutate, made once (a scenario of each kind, a model, a state)."""

    def __init__(self, workdir: Path, scenario_dir: Path) -> None:
        from usarteam.control.hierarchy import build_hierarchy
        from usarteam.control.model import shipped_model_path
        from usarteam.envs import parallel_env, save_state

        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.scenarios = [
            (p.name, p.read_text(encoding="utf-8")) for p in sorted(scenario_dir.glob("*.yaml"))
        ]
        self.hierarchy = build_hierarchy()
        self.model_path = shipped_model_path()
        self.model_raw = self.model_path.read_bytes()
        self.model_payload = json.loads(self.model_raw.split(b"\n", 1)[1])
        # A cut-down copy of the shipped model (at most 3 entries per table, counts only for
        # kept keys): the same hierarchy and structure, ten times faster to fuzz.
        self.small_payload = _cut_payload(self.model_payload, 3)
        env = parallel_env(scenario="cluttered-96", n_robots=2)
        env.reset(seed=5)
        for _ in range(12):
            env.step({a: 2 for a in env.agents})
        self.state = env.get_state()
        self.state_path = save_state(self.workdir / "fixture.npz", self.state)
        self.state_raw = self.state_path.read_bytes()
        self.env = parallel_env(scenario="cluttered-96", n_robots=2)
        self.env.reset(seed=1)


# --- scenario files -------------------------------------------------------------------------

_YAML_SPECIALS = [
    "a: &a [*a]\n",
    "x: &x {y: *x}\n",
    "<<: {rows: 9}\n",
    "rows: !!python/object/apply:os.system ['true']\n",
    "rows: !!binary aGVsbG8=\n",
    "seed: 2001-12-14\n",
    "name: 'unterminated\n",
    "\t- tab\n",
    "\ufeffname: bom\n",
    "name: \x00\n",
]


def _bomb(rng: np.random.Generator) -> str:
    levels = int(rng.integers(3, 10))
    lines = ['l0: &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for k in range(1, levels + 1):
        lines.append(f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n"


def scenario_text(rng: np.random.Generator, fixtures: Fixtures) -> str:
    """One fuzzed scenario file."""
    _, text = fixtures.scenarios[int(rng.integers(len(fixtures.scenarios)))]
    op = rng.random()
    if op < 0.15:
        data = _nudge(yaml.safe_load(text), rng)
        return yaml.safe_dump(data, sort_keys=False)
    if op < 0.6:
        data = yaml.safe_load(text)
        data = _mutate(data, rng, int(rng.integers(1, 4)))
        try:
            return yaml.safe_dump(data, sort_keys=False, allow_unicode=bool(rng.random() < 0.5))
        except yaml.YAMLError:
            return text
    if op < 0.8:
        return (
            _damage(text.encode(), rng)
            .decode("utf-8", errors="surrogateescape")
            .encode("utf-8", errors="surrogateescape")
            .decode("utf-8", errors="replace")
        )
    if op < 0.87:
        return _bomb(rng)
    if op < 0.92:
        depth = int(rng.integers(10, 2000))
        return "rows: " + "[" * depth + "]" * depth + "\n"
    return text + _YAML_SPECIALS[int(rng.integers(len(_YAML_SPECIALS)))]


def _scenario_oracle(path: Path, scene: Any) -> str | None:
    """Why a loaded scene does not match its file (``None``: it does)."""
    from usarteam.scene.render import victim_cells

    data = yaml.safe_load(path.read_text(encoding="utf-8-sig"))
    name = data.get("name") or path.stem
    if scene.name != name or not str(scene.name).isprintable():
        return f"name {scene.name!r} for {name!r}"
    seed = data.get("seed", 0) if data.get("seed") is not None else 0
    if scene.seed != seed or isinstance(data.get("seed"), bool):
        return f"seed {scene.seed!r} for {data.get('seed')!r}"
    if "generator" in data:
        g = data["generator"]
        meta = scene.meta.get("generator", {})
        if meta.get("n_subscenes") != g["n_subscenes"] or len(scene.subscenes) != g["n_subscenes"]:
            return "generator n_subscenes differs"
        if abs(meta.get("area_m2", -1) - g["area_m2"]) > 1e-9:
            return "generator area differs"
    else:
        if scene.shape != (data["rows"], data["cols"]):
            return f"shape {scene.shape}"
        for field, got in (
            ("subscenes", scene.subscenes),
            ("victims", scene.victims),
            ("distractors", scene.distractors),
            ("starts", scene.starts),
            ("objects", scene.objects),
            ("doorways", scene.doorways),
        ):
            if len(data.get(field) or []) != len(got) and field != "doorways":
                return f"{field}: {len(got)} for {len(data.get(field) or [])} in the file"
    seen: set[tuple[int, int]] = set()
    for v in scene.victims:
        for cell in victim_cells(v):
            if cell in seen:
                return f"two victims share cell {cell}"
            seen.add(cell)
    return None


def scenario_case(rng: np.random.Generator, fixtures: Fixtures) -> tuple[str, str]:
    """Load one fuzzed scenario file; returns ``(outcome, detail)``."""
    from usarteam.scene import ScenarioError, load_scene

    path = fixtures.workdir / "case.yaml"
    path.write_text(scenario_text(rng, fixtures), encoding="utf-8", errors="surrogateescape")
    try:
        scene = load_scene(path)
    except ScenarioError as exc:
        msg = str(exc)
        return ("error", msg[:120]) if _one_line(msg) else ("other exception", "bad message")
    why = _scenario_oracle(path, scene)
    return ("ok", "") if why is None else ("silently wrong", why)


# --- CLI argument lists ---------------------------------------------------------------------


class _ReachedError(Exception):
    """The command got past its checks to the work (which the fuzzer does not run)."""


def cli_argv(rng: np.random.Generator, fixtures: Fixtures) -> list[str]:
    """One fuzzed ``usarteam`` argument list."""
    w = fixtures.workdir
    afile = w / "afile.txt"
    afile.write_text("x")
    paths = [
        str(w / "out.json"),
        str(w / "out.png"),
        str(w / "out.csv"),
        str(w / "m.maxq.json"),
        str(w / "new" / "deep" / "x.png"),
        str(w),
        str(w) + "/",
        str(afile / "x.json"),
        "",
        "/dev/null",
        "/proc/nope/x.json",
        str(w / "s.jpg"),
        str(w / "a\nb.png"),
        str(w / "\x1b[31m.json"),
        str(fixtures.model_path),
        str(fixtures.state_path),
    ]
    values = [
        "0",
        "1",
        "2",
        "-1",
        "5",
        "96",
        "1000",
        "500",
        "2e3",
        "nan",
        "inf",
        "-inf",
        "1.5",
        "x",
        "",
        "99999999999999999999999",
        "cluttered-96",
        "default",
        "semi",
        "frontier",
        "study-5",
        "no-such",
    ]
    commands = [
        ["run"],
        ["run"],
        ["train"],
        ["train"],
        ["scene", "show"],
        ["demo"],
        ["report"],
        ["nope"],
        [],
        ["--version"],
        ["scene"],
    ]
    flags = {
        "run": [
            *("--scenario", "--robots", "--mode", "--seed", "--scene-seed", "--json", "--map"),
            *("--timeline", "--model"),
        ],
        "train": [
            *("--robots", "--team-sizes", "--trials", "--seed", "--out", "--area"),
            *("--subscenes", "--csv", "--png", "--per-robot-tables", "--quiet"),
        ],
        "show": ["--seed", "--out"],
        "demo": ["--out", "--scenario", "--robots", "--mode", "--seed"],
        "report": ["--out", "--weights"],
    }
    path_flags = {"--json", "--map", "--timeline", "--model", "--out", "--csv", "--png"}
    argv = list(commands[int(rng.integers(len(commands)))])
    key = argv[-1] if argv else ""
    if key == "report":
        argv.append(paths[int(rng.integers(len(paths)))])
    if key == "show":
        argv.append(
            values[int(rng.integers(len(values)))] if rng.random() < 0.3 else "cluttered-96"
        )
    for _ in range(int(rng.integers(0, 5))):
        pool = flags.get(key, ["--x"]) + ["--bogus", "-h"] * (rng.random() < 0.05)
        flag = pool[int(rng.integers(len(pool)))]
        argv.append(flag)
        if flag in ("--per-robot-tables", "--quiet", "-h", "--bogus"):
            continue
        if flag in path_flags and rng.random() < 0.8:
            argv.append(paths[int(rng.integers(len(paths)))])
        else:
            argv.append(values[int(rng.integers(len(values)))])
        if flag == "--team-sizes" and rng.random() < 0.5:
            argv.append(values[int(rng.integers(len(values)))])
    return argv


def cli_case(
    rng: np.random.Generator, fixtures: Fixtures, main: Callable[[list[str]], int]
) -> tuple[str, str]:
    """Run ``main`` (``usarteam.cli.main``) on a fuzzed argument list, stopping at the work.

    The missions and the training are replaced by :class:`_ReachedError` (the fuzzer checks the
    argument and path checks, not the missions); stderr is captured.
    """
    import contextlib as cl

    import usarteam.control.training as training
    import usarteam.experiments.plots as plots
    import usarteam.experiments.trial as trial

    argv = cli_argv(rng, fixtures)

    def reached(*args: Any, **kwargs: Any) -> Any:
        raise _ReachedError

    import usarteam.scene as scene_pkg

    real_resolve = scene_pkg.resolve_scene

    def resolve(name: str, seed: int | None = None) -> Any:
        # Built-in scenes are the same every time: generate each (name, seed) once. Scenario
        # files go through the real loader.
        key = (name, seed)
        if name in _BUILTIN_NAMES:
            if key not in _SCENES:
                _SCENES[key] = real_resolve(name, seed=seed)
            return _SCENES[key]
        return real_resolve(name, seed=seed)

    saved = (trial.run_trial, training.train, plots.save_rgb_png)
    trial.run_trial, training.train, plots.save_rgb_png = reached, reached, reached
    scene_pkg.resolve_scene = resolve
    err, out = io.StringIO(), io.StringIO()
    try:
        with cl.redirect_stderr(err), cl.redirect_stdout(out):
            try:
                code = main(argv)
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
    except _ReachedError:
        why = _cli_oracle(argv)
        return ("ok", "") if why is None else ("silently wrong", f"{why}: {argv!r}"[:200])
    finally:
        trial.run_trial, training.train, plots.save_rgb_png = saved
        scene_pkg.resolve_scene = real_resolve
    lines = err.getvalue().strip().splitlines()
    if code == 0:
        return ("ok", "")
    if code == 2 and len(lines) == 1 and _one_line(lines[0], 600):
        return ("error", lines[0][:120])
    return ("other exception", f"exit {code}, stderr {err.getvalue()[-200:]!r}, argv {argv!r}")


_BUILTIN_NAMES = {"study-5", "study-10", "study-15", "study-20", "cluttered-96", "default"}
_SCENES: dict[tuple[str, int | None], Any] = {}


def _cli_oracle(argv: list[str]) -> str | None:
    """A command that reached its work must have had only good output paths and values."""
    from usarteam.files import OutputPathError, check_output_path

    for flag, value in itertools.pairwise(argv):
        if flag in ("--json", "--map", "--timeline", "--csv", "--png"):
            try:
                check_output_path(value)
            except OutputPathError:
                return f"{flag} {value!r} reached the work"
        if flag in ("--seed", "--scene-seed", "--robots", "--trials", "--subscenes"):
            try:
                if int(value) < 0:
                    return f"{flag} {value} reached the work"
            except ValueError:
                return f"{flag} {value!r} reached the work"
        if flag == "--area":
            try:
                a = float(value)
            except ValueError:
                return f"--area {value!r} reached the work"
            if not (math.isfinite(a) and a > 0):
                return f"--area {value} reached the work"
    return None


# --- model / checkpoint payloads ------------------------------------------------------------


def _canonical(payload: Any) -> Any:
    """A payload with every table list turned into ``{key json: value}`` (order-free)."""

    def tab(entries: Any) -> Any:
        if not isinstance(entries, list):
            return entries
        out = {}
        for e in entries:
            if not (isinstance(e, list) and len(e) == 2):
                return ("not entries", json.dumps(entries, sort_keys=True))
            k = json.dumps(e[0], sort_keys=True)
            if k in out:
                return ("duplicate", json.dumps(entries, sort_keys=True))
            v = e[1]
            out[k] = (type(v).__name__ if isinstance(v, bool) else "num", v)
        return out

    p = copy.deepcopy(payload)
    for ts in (p.get("tables") or {}).values() if isinstance(p.get("tables"), dict) else []:
        if not isinstance(ts, dict):
            continue
        for sec in ("V", "C", "C_tilde"):
            s = ts.get(sec)
            if isinstance(s, dict):
                for name, v in s.items():
                    s[name] = (
                        {kid: tab(x) for kid, x in v.items()} if isinstance(v, dict) else tab(v)
                    )
        if "N" not in ts and isinstance(ts.get("V"), dict) and isinstance(ts.get("C"), dict):
            # A file without counts loads with zero counts (documented): empty count tables.
            ts["N"] = {
                "V": {name: [] for name in ts["V"]},
                "C": {
                    name: {kid: [] for kid in kids} if isinstance(kids, dict) else kids
                    for name, kids in ts["C"].items()
                },
            }
        n = ts.get("N")
        if isinstance(n, dict):
            for sec in ("V", "C"):
                s = n.get(sec)
                if isinstance(s, dict):
                    for name, v in s.items():
                        s[name] = (
                            {kid: tab(x) for kid, x in v.items()} if isinstance(v, dict) else tab(v)
                        )
    return p


def _with_checksum(body: bytes) -> bytes:
    header = {
        "format": "usarteam.maxq.tables",
        "payload_bytes": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
        "version": 1,
    }
    return json.dumps(header, sort_keys=True).encode() + b"\n" + body


def _cut_payload(payload: dict[str, Any], keep: int) -> dict[str, Any]:
    p = copy.deepcopy(payload)
    for ts in p["tables"].values():
        kept: dict[int, set[str]] = {}

        def cut(entries: list[Any], slot: int, kept: dict[int, set[str]] = kept) -> list[Any]:
            out = entries[:keep]
            kept[slot] = {json.dumps(e[0]) for e in out}
            return out

        def cut_counts(
            entries: list[Any], slot: int, kept: dict[int, set[str]] = kept
        ) -> list[Any]:
            return [e for e in entries if json.dumps(e[0]) in kept.get(slot, set())]

        slots: dict[tuple[str, str, str | None], int] = {}
        for sec in ("V", "C", "C_tilde"):
            for name, v in ts[sec].items():
                if isinstance(v, dict):
                    for kid in v:
                        slot = slots.setdefault((sec, name, kid), len(slots))
                        v[kid] = cut(v[kid], slot)
                else:
                    slot = slots.setdefault((sec, name, None), len(slots))
                    ts[sec][name] = cut(v, slot)
        for sec in ("V", "C"):
            for name, v in ts.get("N", {}).get(sec, {}).items():
                if isinstance(v, dict):
                    for kid in v:
                        v[kid] = cut_counts(v[kid], slots[(sec, name, kid)])
                else:
                    ts["N"][sec][name] = cut_counts(v, slots[(sec, name, None)])
    return p


def checkpoint_blob(rng: np.random.Generator, fixtures: Fixtures) -> bytes:
    """One fuzzed model file (mostly with a valid checksum over a malformed payload)."""
    op = rng.random()
    if op < 0.05:
        return _damage(fixtures.model_raw, rng)
    full = rng.random() < 0.05
    payload = fixtures.model_payload if full else fixtures.small_payload
    if op < 0.12:
        body = json.dumps(payload, separators=(",", ":")).encode()  # valid as it is
    elif op < 0.75:
        body = json.dumps(
            _mutate(payload, rng, int(rng.integers(1, 4))), separators=(",", ":"), allow_nan=True
        ).encode()
    else:
        body = json.dumps(payload, separators=(",", ":")).encode()
        tricks = [
            (b"]]", b"],[[1],NaN]]"),
            (b"]]", b"],[[1],Infinity]]"),
            (b"]]", b"],[[1],1" + b"0" * 400 + b"]]"),
            (b'"metadata":{', b'"metadata":{"k":1,"k":2,'),
            (b'"V":{', b'"V":{"North":[],'),
            (b'"tables":{', b'"tables":{"default":{},'),
            (b"]]", b"],[" + b"[" * 900 + b"1" + b"]" * 900 + b",0.5]]"),
            (b"]]", b"],[[1],true]]"),
            (b"]]", b'],[{"a":1},0.5]]'),
            (b'"hierarchy_sha256":"', b'"hierarchy_sha256":"0'),
        ]
        old, new = tricks[int(rng.integers(len(tricks)))]
        if old in body:
            cut = [i for i in range(len(body)) if body.startswith(old, i)][:50]
            i = cut[int(rng.integers(len(cut)))]
            body = body[:i] + new + body[i + len(old) :]
    return _with_checksum(body)


def checkpoint_case(rng: np.random.Generator, fixtures: Fixtures) -> tuple[str, str]:
    """Load one fuzzed model file; returns ``(outcome, detail)``."""
    from usarteam.maxq import CheckpointError, load_checkpoint
    from usarteam.maxq.checkpoint import checkpoint_bytes

    path = fixtures.workdir / "case.maxq.json"
    blob = checkpoint_blob(rng, fixtures)
    path.write_bytes(blob)
    try:
        ckpt = load_checkpoint(path, fixtures.hierarchy)
    except CheckpointError as exc:
        msg = str(exc)
        return ("error", msg[:120]) if _one_line(msg) else ("other exception", "bad message")
    # Oracle: the loaded tables save back to the payload that was read.
    again = json.loads(checkpoint_bytes(ckpt.tables, ckpt.metadata).split(b"\n", 1)[1])
    read = json.loads(blob.split(b"\n", 1)[1])
    if _canonical(again) != _canonical(read):
        return ("silently wrong", "the loaded tables do not save back to the file's payload")
    return ("ok", "")


# --- env state files ------------------------------------------------------------------------


def _random_array(rng: np.random.Generator, like: np.ndarray) -> np.ndarray:
    op = rng.random()
    if op < 0.25:
        dtype = [np.int64, np.float64, np.uint8, np.bool_, np.int8, np.float32][
            int(rng.integers(6))
        ]
        with np.errstate(invalid="ignore", over="ignore"):
            return like.astype(dtype)
    if op < 0.45:
        out = like.copy()
        if out.size:
            flat = out.reshape(-1)
            i = int(rng.integers(flat.size))
            if out.dtype.kind == "f":
                flat[i] = [np.nan, np.inf, -1.0, 1e30][int(rng.integers(4))]
            elif out.dtype.kind == "b":
                flat[i] = not flat[i]
            else:
                info = np.iinfo(out.dtype)
                flat[i] = (
                    [info.min, info.max, -1, 7, 99, 0][int(rng.integers(6))]
                    if (info.min < 0)
                    else [info.max, 0, 7, 99][int(rng.integers(4))]
                )
        return out
    if op < 0.65:
        shape = tuple(int(rng.integers(0, 4)) for _ in range(int(rng.integers(0, 4))))
        return np.zeros(shape, dtype=like.dtype)
    if op < 0.8:
        return np.full(like.shape, np.nan) if like.size else np.zeros(3)
    return like.reshape(-1) if like.ndim > 1 else like.reshape(1, -1)


def _mutate_state(state: dict[str, Any], rng: np.random.Generator) -> Any:
    state = copy.deepcopy(state)
    if rng.random() < 0.1:
        return state  # a valid state as it is
    for _ in range(1 if rng.random() < 0.7 else 2):
        paths = [p for p in _paths(state) if p]
        path = paths[int(rng.integers(len(paths)))]
        parent = _get(state, path[:-1])
        value = parent[path[-1]]
        op = rng.random()
        if isinstance(value, np.ndarray) and op < 0.8:
            parent[path[-1]] = _random_array(rng, value)
        elif op < 0.9:
            parent[path[-1]] = _interesting(rng)
        elif isinstance(parent, dict):
            del parent[path[-1]]
    return state


def state_case(rng: np.random.Generator, fixtures: Fixtures) -> tuple[str, str]:
    """Load a fuzzed state file and restore it into an env; returns ``(outcome, detail)``."""
    from usarteam.envs import StateFileError, load_state, save_state

    path = fixtures.workdir / "case.npz"
    op = rng.random()
    if op < 0.3:
        path.write_bytes(_damage(fixtures.state_raw, rng))
    elif op < 0.4:
        path.write_bytes(_zip_trick(rng, fixtures))
    else:
        try:
            save_state(path, _mutate_state(fixtures.state, rng))
        except ValueError:
            return ("error", "save_state refused a state that is not plain data")
    env = fixtures.env
    try:
        loaded = load_state(path)
        env.set_state(loaded)
    except StateFileError as exc:
        msg = str(exc)
        if "cannot be restored" in msg:
            return ("other exception", msg[:200])
        return ("error", msg[:120]) if _one_line(msg) else ("other exception", "bad message")
    if not _same(env.get_state(), loaded):
        return ("silently wrong", "the env does not read back the state it was given")
    for _ in range(3):
        if not env.agents:  # a state of an ended episode: nothing to step
            break
        env.step({a: int(rng.integers(6)) for a in env.agents})
    return ("ok", "")


def _zip_trick(rng: np.random.Generator, fixtures: Fixtures) -> bytes:
    """A zip whose members lie: big declared sizes, a plain .npy, bad headers."""
    buf = io.BytesIO()
    op = rng.random()
    if op < 0.3:
        np.save(buf, np.arange(int(rng.integers(1, 100))))
        return buf.getvalue()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        hdr = io.BytesIO()
        shape = [(10**12,), (2**40, 2**40), (3,), (-1,)][int(rng.integers(4))]
        with contextlib.suppress(ValueError):
            np.lib.format.write_array_header_1_0(
                hdr,
                {
                    "descr": ["<f8", "|O", "<i8"][int(rng.integers(3))],
                    "fortran_order": False,
                    "shape": shape,
                },
            )
        zf.writestr("sim/world/rows.npy", hdr.getvalue() + b"\0" * 24)
        doc = json.dumps({"version": 1, "state": {"x": {"__array__": "sim/world/rows"}}})
        js = io.BytesIO()
        np.save(js, np.frombuffer(doc.encode(), dtype=np.uint8))
        zf.writestr("__json__.npy", js.getvalue())
    return buf.getvalue()


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
        )
    return type(a) is type(b) and a == b


# --- one case of any kind -------------------------------------------------------------------


def run_case(
    kind: str,
    rng: np.random.Generator,
    fixtures: Fixtures,
    *,
    main: Callable[[list[str]], int] | None = None,
    limit_s: float = 20.0,
) -> tuple[str, str]:
    """One case of ``kind`` under a time limit; any exception other than the documented
    ones is caught and classified as ``other exception``."""
    try:
        with time_limit(limit_s):
            if kind == "scenario":
                return scenario_case(rng, fixtures)
            if kind == "cli":
                if main is None:
                    raise ValueError("the cli kind needs main= (usarteam.cli.main)")
                return cli_case(rng, fixtures, main)
            if kind == "checkpoint":
                return checkpoint_case(rng, fixtures)
            if kind == "state":
                return state_case(rng, fixtures)
            raise ValueError(f"unknown kind {kind!r}; expected one of {KINDS}")
    except CaseTimeout:
        return ("hang", f"over {limit_s} s of CPU or {15 * limit_s} s of wall time")
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        return ("other exception", f"{type(exc).__name__}: {str(exc)[:200]}")
