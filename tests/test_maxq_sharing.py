"""Shared tables: interchangeable children (``Subtask.shared_completions``) and primitives
(``Primitive.value_table``) learn one table, which copies and checkpoints keep shared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from usarteam.maxq import (
    AgentConfig,
    CheckpointError,
    Constant,
    EpsilonGreedy,
    Hierarchy,
    HierarchyError,
    MaxQAgent,
    MaxQTables,
    Primitive,
    Subtask,
    load_tables,
    save_tables,
)


def _options(shared: bool) -> Hierarchy:
    """Root picks option 0 or 1; an option's worth is its state entry (the state is the pair
    of option values), so the position carries no meaning."""
    opts = [
        Primitive(
            f"Take{k}",
            action=k,
            abstraction=lambda s, k=k: s[k],
            value_table="Take" if shared else None,
        )
        for k in range(2)
    ]
    root = Subtask(
        "Root",
        children=["Take0", "Take1"],
        terminal=lambda s, p: False,
        abstraction=lambda s, p: (),
        child_abstractions={
            "Take0": lambda s, p: s[0],
            "Take1": lambda s, p: s[1],
        },
        shared_completions=[("Take0", "Take1")] if shared else (),
    )
    return Hierarchy("Root", [*opts, root])


def test_shared_children_use_one_table() -> None:
    h = _options(shared=True)
    t = MaxQTables(h)
    root, t0, t1 = h.index("Root"), h.index("Take0"), h.index("Take1")
    assert t.V[t0] is t.V[t1] and t.NV[t0] is t.NV[t1]
    assert t.C[root][0] is t.C[root][1] and t.NC[root][0] is t.NC[root][1]
    t.V[t0]["good"] = 5.0
    assert t.V[t1]["good"] == 5.0 and t.size() == 1
    copy = t.copy()
    assert copy.V[t0] is copy.V[t1] and copy.V[t0] == {"good": 5.0}
    assert copy.V[t0] is not t.V[t0]
    plain = MaxQTables(_options(shared=False))
    assert plain.V[t0] is not plain.V[t1] and plain.C[root][0] is not plain.C[root][1]


def test_what_is_learned_for_one_option_holds_for_the_other() -> None:
    """Rewards: 1 for taking a 'good' option, 0 for a 'bad' one. Trained only on states where
    the good option is at position 0, the shared agent still picks it at position 1."""
    picks = {}
    for shared in (False, True):
        h = _options(shared)
        cfg = AgentConfig(learning_rate=Constant(0.5), exploration=EpsilonGreedy(Constant(1.0)))
        agent = MaxQAgent(h, cfg, np.random.default_rng(0))
        state = ("good", "bad")
        for _ in range(200):
            prim = agent.act(state)
            reward = 1.0 if state[int(prim.action)] == "good" else 0.0
            agent.observe(reward, state, terminated=True)
        flipped = ("bad", "good")
        picks[shared] = agent.q_values("Root", flipped)
    assert picks[True]["Take1"] > picks[True]["Take0"]
    # Without sharing, position 1 never saw 'good': nothing tells the options apart.
    assert picks[False]["Take1"] <= picks[False]["Take0"]


def test_checkpoints_keep_the_sharing(tmp_path: Path) -> None:
    h = _options(shared=True)
    t = MaxQTables(h)
    t.V[h.index("Take0")]["good"] = 2.5
    t.C[h.index("Root")][0]["bad"] = -1.0
    path = save_tables(tmp_path / "opts.maxq.json", t)
    back = load_tables(path, h)
    assert back.V[h.index("Take1")] == {"good": 2.5}
    assert back.C[h.index("Root")][1] == {"bad": -1.0}
    assert back.V[h.index("Take0")] is back.V[h.index("Take1")]
    # Sharing changes what the tables mean: a file of the unshared hierarchy is refused.
    with pytest.raises(CheckpointError, match="hierarchy"):
        load_tables(path, _options(shared=False))


def test_bad_groups_are_rejected() -> None:
    def build(groups) -> Hierarchy:
        root = Subtask(
            "Root",
            children=["A", "B"],
            terminal=lambda s, p: False,
            abstraction=lambda s, p: (),
            shared_completions=groups,
        )
        return Hierarchy("Root", [Primitive("A"), Primitive("B"), root])

    with pytest.raises(HierarchyError, match="at least two children"):
        build([("A",)])
    with pytest.raises(HierarchyError, match="at least two children"):
        build(["AB"])
    with pytest.raises(HierarchyError, match="'C', which is not a child"):
        build([("A", "C")])
    with pytest.raises(HierarchyError, match="more than one shared_completions group"):
        build([("A", "B"), ("B", "A")])
    h = build([("A", "B")])
    assert h.shared_completions(h.index("Root")) == [[0, 1]]
