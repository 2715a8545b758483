"""Fuzzers in the suite (issue 15), bounded: every fuzzed scenario file, argument list, model
payload and state file gives the documented one-line error or a valid result that matches
its input; never another exception, never a hang (benchmarks/fuzz.py runs 10,000 of each)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from usarteam.cli import main as cli_main
from usarteam.testing.fuzz import Fixtures, run_case

REPO = Path(__file__).resolve().parents[1]
BOUNDED = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory) -> Fixtures:
    return Fixtures(tmp_path_factory.mktemp("fuzz"), REPO / "scenarios")


def _check(outcome: tuple[str, str]) -> None:
    assert outcome[0] in ("ok", "error"), outcome


@pytest.mark.parametrize("kind", ["scenario", "cli", "checkpoint", "state"])
def test_seeded_mutations(fixtures: Fixtures, kind: str) -> None:
    @BOUNDED
    @given(st.integers(0, 2**32 - 1))
    def one(seed: int) -> None:
        _check(run_case(kind, np.random.default_rng(seed), fixtures, main=cli_main, limit_s=30))

    one()


@BOUNDED
@given(st.binary(max_size=3000))
def test_scenario_bytes(fixtures: Fixtures, data: bytes) -> None:
    from usarteam.scene import ScenarioError, load_scene

    path = fixtures.workdir / "bytes.yaml"
    path.write_bytes(data)
    try:
        load_scene(path)
    except ScenarioError as exc:
        assert "\n" not in str(exc) and str(exc).isprintable()


_TOKENS = [
    "run", "train", "scene", "show", "demo", "--robots", "--seed", "--json", "--map",
    "--out", "--area", "--trials", "--subscenes", "--model", "--mode", "semi", "frontier",
    "-1", "0", "3", "nan", "inf", "", "x.png", "x.jpg", "/", "/dev/null", "cluttered-96",
]  # fmt: skip


@BOUNDED
@given(st.lists(st.sampled_from(_TOKENS), max_size=8))
def test_cli_token_lists(fixtures: Fixtures, monkeypatch_tokens: None, argv: list[str]) -> None:
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli_main(argv)
        except SystemExit as exc:
            code = exc.code
        except _Stop:
            return
    lines = err.getvalue().strip().splitlines()
    assert code in (0, 2), (argv, err.getvalue())
    if code == 2:
        assert len(lines) == 1 and lines[0].isprintable(), (argv, lines)


class _Stop(Exception):  # noqa: N818 - a control-flow signal, not an error
    pass


@pytest.fixture()
def monkeypatch_tokens(monkeypatch, tmp_path, fixtures: Fixtures):
    def stop(*args, **kwargs):
        raise _Stop

    monkeypatch.setattr("usarteam.experiments.trial.run_trial", stop)
    monkeypatch.setattr("usarteam.control.training.train", stop)
    monkeypatch.setattr("usarteam.experiments.plots.save_rgb_png", stop)
    monkeypatch.chdir(fixtures.workdir)


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=20,
)


@BOUNDED
@given(st.sampled_from(["tables", "V", "C", "C_tilde", "N", "metadata", "hierarchy"]), _JSON)
def test_checkpoint_payload_trees(fixtures: Fixtures, where: str, value) -> None:
    import copy

    from usarteam.maxq import CheckpointError, load_checkpoint

    payload = copy.deepcopy(fixtures.small_payload)
    if where in ("tables", "metadata", "hierarchy"):
        payload[where] = value
    else:
        payload["tables"]["default"][where] = value
    body = json.dumps(payload, separators=(",", ":")).encode()
    header = {
        "format": "usarteam.maxq.tables",
        "payload_bytes": len(body),
        "sha256": hashlib.sha256(body).hexdigest(),
        "version": 1,
    }
    path = fixtures.workdir / "tree.maxq.json"
    path.write_bytes(json.dumps(header).encode() + b"\n" + body)
    try:
        load_checkpoint(path, fixtures.hierarchy)
    except CheckpointError as exc:
        assert "\n" not in str(exc)
    else:  # only a metadata object can be anything and still load
        assert where == "metadata" and isinstance(value, dict)
