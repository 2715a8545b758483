"""Declarative hierarchies: validation errors name the task and the problem; expansion."""

from __future__ import annotations

import pytest

from usarteam.maxq import Call, Hierarchy, HierarchyError, Primitive, Subtask, constant_key


def _sub(name: str, children: list, **kw) -> Subtask:
    return Subtask(
        name,
        children=children,
        terminal=lambda s, p: False,
        abstraction=lambda s, p: s,
        **kw,
    )


def test_duplicate_names_rejected() -> None:
    with pytest.raises(HierarchyError, match="duplicate task name 'A'"):
        Hierarchy("Root", [_sub("Root", ["A"]), Primitive("A"), Primitive("A")])


def test_composite_without_children_rejected() -> None:
    with pytest.raises(HierarchyError, match=r"subtask 'Empty' has no children"):
        Hierarchy("Root", [_sub("Root", ["Empty"]), _sub("Empty", [])])


def test_unknown_child_rejected() -> None:
    with pytest.raises(HierarchyError, match=r"subtask 'Root': child 'Missing' is not defined"):
        Hierarchy("Root", [_sub("Root", ["Missing"])])


def test_cycle_rejected_with_path() -> None:
    tasks = [_sub("Root", ["A"]), _sub("A", ["B", "Go"]), _sub("B", ["A"]), Primitive("Go")]
    with pytest.raises(HierarchyError, match=r"cycle: A -> B -> A"):
        Hierarchy("Root", tasks)


def test_parameter_binding_checked() -> None:
    nav = _sub("Nav", ["Go"], params=("t",))
    with pytest.raises(HierarchyError, match=r"subtask 'Root': child 'Nav' binds parameters \[\]"):
        Hierarchy("Root", [_sub("Root", ["Nav"]), nav, Primitive("Go")])
    with pytest.raises(
        HierarchyError, match=r"binds parameters \['u'\] but 'Nav' declares \['t'\]"
    ):
        Hierarchy("Root", [_sub("Root", [Call("Nav", {"u": 1})]), nav, Primitive("Go")])
    with pytest.raises(HierarchyError, match="not data"):
        Hierarchy("Root", [_sub("Root", [Call("Nav", {"t": 1.5})]), nav, Primitive("Go")])


def test_unreachable_and_bad_root_rejected() -> None:
    with pytest.raises(HierarchyError, match=r"\['Extra'\] are not reachable"):
        Hierarchy("Root", [_sub("Root", ["Go"]), Primitive("Go"), Primitive("Extra")])
    with pytest.raises(HierarchyError, match="root 'Go' must be a Subtask"):
        Hierarchy("Go", [Primitive("Go")])
    with pytest.raises(HierarchyError, match="root 'Nope' is not among"):
        Hierarchy("Nope", [Primitive("Go")])


def test_child_abstraction_must_name_a_child() -> None:
    bad = _sub("Root", ["Go"], child_abstractions={"Stop": lambda s, p: s})
    with pytest.raises(HierarchyError, match=r"child_abstractions names 'Stop'"):
        Hierarchy("Root", [bad, Primitive("Go")])


def test_hierarchy_error_is_value_error() -> None:
    assert issubclass(HierarchyError, ValueError)


def test_parameterised_nodes_are_expanded_and_shared() -> None:
    nav = _sub("Nav", ["Go"], params=("t",))
    calls = [Call("Nav", {"t": 0}), Call("Nav", {"t": 1})]
    h = Hierarchy(
        "Root",
        [_sub("Root", ["A", "B"]), _sub("A", calls), _sub("B", calls[:1]), nav, Primitive("Go")],
    )
    assert h.names == ["Root", "A", "B", "Nav(t=0)", "Nav(t=1)", "Go"]
    assert h.node("B").children == (h.index("Nav(t=0)"),)
    assert dict(h.node("Nav(t=1)").params) == {"t": 1}
    fp = h.fingerprint()
    assert fp["nodes"][3] == {
        "name": "Nav(t=0)",
        "kind": "subtask",
        "template": "Nav",
        "params": ["t"],
        "children": ["Go"],
        "pseudo_reward": False,
    }
    with pytest.raises(HierarchyError, match="no node named 'Nav'"):
        h.index("Nav")


def test_primitive_action_defaults_to_name() -> None:
    assert Primitive("Go").action == "Go"
    assert Primitive("Go", action=3, abstraction=constant_key).action == 3
