"""The MAXQ API fails early (issue 15): declaration mistakes name the task at build time;
parameters pass from a parent to its children (the docs/maxq.md worked example)."""

from __future__ import annotations

import numpy as np
import pytest

from usarteam.maxq import (
    AgentConfig,
    Call,
    CheckpointError,
    ConfigError,
    Constant,
    EpsilonGreedy,
    FlatQConfig,
    Hierarchy,
    HierarchyError,
    MaxQAgent,
    MaxQTables,
    Param,
    Primitive,
    Subtask,
    constant_key,
    load_tables,
    save_tables,
)


def _small(**root_kwargs) -> Hierarchy:
    kwargs = {
        "children": ["North"],
        "terminal": lambda s, p: False,
        "abstraction": lambda s, p: s,
    }
    kwargs.update(root_kwargs)
    return Hierarchy("Root", [Subtask("Root", **kwargs), Primitive("North")])


@pytest.mark.parametrize(
    ("build", "needle"),
    [
        (
            lambda: Hierarchy(
                "Root",
                [
                    Subtask("Root", ["North"], lambda s, p: False, lambda s, p: s),
                    Primitive("North", abstraction=lambda s, p: s),
                ],
            ),
            "primitive 'North': abstraction has the signature (s, p) but is called as "
            "abstraction(state)",
        ),
        (lambda: _small(terminal=lambda s: False), "subtask 'Root': terminal has the signature"),
        (lambda: _small(abstraction=lambda: 0), "subtask 'Root': abstraction has the signature"),
        (lambda: _small(pseudo_reward=lambda s: 0.0), "subtask 'Root': pseudo_reward"),
        (lambda: _small(available=lambda s, p, q: [True]), "subtask 'Root': available"),
        (lambda: _small(coordination=lambda a, b: ()), "subtask 'Root': coordination"),
        (lambda: _small(children="North"), "children must be a list of names or Calls"),
        (
            lambda: Hierarchy(
                "Root",
                [
                    Subtask("Root", [Call("A", {"t": 1})], lambda s, p: False, lambda s, p: ()),
                    Subtask("A", ["North"], lambda s, p: False, lambda s, p: (), params="t"),
                    Primitive("North"),
                ],
            ),
            "subtask 'A': params must be a list of parameter names",
        ),
        (lambda: _small(exploration=0.1), "exploration must be an Exploration policy"),
        (
            lambda: _small(child_abstractions={"North": lambda s: s}),
            "child_abstractions['North'] has the signature",
        ),
    ],
)
def test_declaration_mistakes_fail_at_build_time(build, needle) -> None:
    with pytest.raises(HierarchyError) as info:
        build()
    assert needle in str(info.value)


def test_schedules_must_be_schedules() -> None:
    with pytest.raises(ConfigError, match=r"learning_rate must be a Schedule.*Constant\(0\.3\)"):
        AgentConfig(learning_rate=0.3)
    with pytest.raises(ConfigError, match=r"exploration must be.*EpsilonGreedy\(Constant\(0\.1"):
        AgentConfig(exploration=0.1)
    with pytest.raises(ConfigError, match="learning_rate"):
        FlatQConfig(learning_rate=0.3)
    with pytest.raises(ConfigError, match="gamma"):
        AgentConfig(gamma=True)
    with pytest.raises(ConfigError, match=r"rng must be a numpy\.random\.Generator"):
        MaxQAgent(_small(), rng=3)


def test_float_state_keys_fail_when_first_seen_naming_the_node() -> None:
    h = Hierarchy(
        "Root",
        [
            Subtask("Root", ["North"], lambda s, p: False, lambda s, p: s),
            Primitive("North", abstraction=lambda s: s / 2),
        ],
    )
    agent = MaxQAgent(h)
    agent.act(3)
    with pytest.raises(
        HierarchyError, match=r"primitive 'North': abstraction returned the key 1\.5"
    ):
        agent.observe(-1.0, 4)
    h2 = _small(abstraction=lambda s, p: (s, [1]))
    agent = MaxQAgent(h2)
    with pytest.raises(
        HierarchyError, match=r"subtask 'Root': abstraction returned the key \(1, \[1\]\)"
    ):
        agent.act(1)
    h3 = _small(abstraction=lambda s, p: (s, 0.25))
    agent = MaxQAgent(h3)
    agent.act(1)
    with pytest.raises(HierarchyError, match="subtask 'Root': the abstraction of child 'North'"):
        agent.observe(-1.0, 2)


def test_tables_of_another_hierarchy(tmp_path) -> None:
    a, b = _small(), _small()
    with pytest.raises(HierarchyError, match=r"another Hierarchy object.*of the same shape"):
        MaxQAgent(a, tables=MaxQTables(b))
    other = Hierarchy(
        "Root",
        [
            Subtask("Root", ["South"], lambda s, p: False, lambda s, p: s),
            Primitive("South"),
        ],
    )
    path = save_tables(tmp_path / "t.json", MaxQTables(a))
    with pytest.raises(CheckpointError, match="written for a different hierarchy"):
        load_tables(path, other)


# --- the worked example of docs/maxq.md: a parent's parameter passed on to its child ---------

DOOR_AT = {0: 0, 1: 4}
"""Door d is at position DOOR_AT[d] of a corridor of cells 0..4."""


def doors_hierarchy() -> Hierarchy:
    """State: (position, doors open as a tuple of bools)."""

    def at(s, p):
        return s[0] == DOOR_AT[p["t"][1]]

    return Hierarchy(
        "Root",
        [
            Subtask(
                "Root",
                children=[Call("OpenDoor", {"d": d}) for d in DOOR_AT],
                terminal=lambda s, p: all(s[1]),
                abstraction=lambda s, p: s[1],
            ),
            Subtask(
                "OpenDoor",
                params=["d"],
                # OpenDoor(d=k) navigates to ("door", k): the child's parameter comes from
                # the parent's.
                children=[Call("Navigate", {"t": Param("d", lambda d: ("door", d))}), "Push"],
                terminal=lambda s, p: s[1][p["d"]],
                abstraction=lambda s, p: s[0] == DOOR_AT[p["d"]],
            ),
            Subtask(
                "Navigate",
                params=["t"],
                children=["Left", "Right"],
                terminal=at,
                abstraction=lambda s, p: s[0],
            ),
            Primitive("Left", action=-1, abstraction=constant_key),
            Primitive("Right", action=+1, abstraction=constant_key),
            Primitive("Push", action=0, abstraction=lambda s: s),
        ],
    )


def _step(state, action):
    pos, doors = state
    if action == 0:
        opened = tuple(o or DOOR_AT[d] == pos for d, o in enumerate(doors))
        return (pos, opened), -1.0
    return (min(4, max(0, pos + action)), doors), -1.0


def test_parent_parameters_pass_to_children_and_learn() -> None:
    h = doors_hierarchy()
    assert "Navigate(t=('door', 0))" in h.names and "Navigate(t=('door', 1))" in h.names
    assert h.node("OpenDoor(d=1)").children == (
        h.index("Navigate(t=('door', 1))"),
        h.index("Push"),
    )
    config = AgentConfig(learning_rate=Constant(0.5), exploration=EpsilonGreedy(Constant(0.2)))
    agent = MaxQAgent(h, config, np.random.default_rng(1))
    for _ in range(60):
        state = (2, (False, False))
        for _ in range(200):
            prim = agent.act(state)
            state, reward = _step(state, prim.action)
            done = all(state[1])
            agent.observe(reward, state, terminated=done)
            if done:
                break
        agent.reset()
    agent.training = False
    state, steps = (2, (False, False)), 0
    while not all(state[1]) and steps < 50:
        state, _ = _step(state, agent.act(state).action)
        agent.observe(-1.0, state, terminated=all(state[1]))
        steps += 1
    assert all(state[1]) and steps == 8  # 2 steps to one door, push, 4 to the other, push


def test_param_mistakes_name_the_subtask() -> None:
    def build(params, fn=None):
        return Hierarchy(
            "Root",
            [
                Subtask("Root", [Call("A", {"d": 1})], lambda s, p: False, lambda s, p: ()),
                Subtask(
                    "A",
                    [Call("B", {"t": Param("e" if params else "d", fn)})],
                    lambda s, p: False,
                    lambda s, p: (),
                    params=["d"],
                ),
                Subtask("B", ["Go"], lambda s, p: False, lambda s, p: (), params=["t"]),
                Primitive("Go"),
            ],
        )

    with pytest.raises(HierarchyError, match=r"subtask 'A': child 'B' parameter 't': Param\('e'\)"):
        build(True)
    with pytest.raises(HierarchyError, match=r"subtask 'A\(d=1\)'.*is not data"):
        build(False, lambda d: [d])
    with pytest.raises(HierarchyError, match=r"Param\('d'\)\.fn\(1\) raised ZeroDivisionError"):
        build(False, lambda d: d / 0)
    assert "B(t=1)" in build(False).names
