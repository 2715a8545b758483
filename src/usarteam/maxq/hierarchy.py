"""Declarative MAXQ task hierarchies (Dietterich 2000): primitives, subtasks, parameters.

A hierarchy is declared as a list of :class:`Primitive` and :class:`Subtask` *templates* and a
root name. A subtask lists its children either by name or, for a parameterised child, as a
:class:`Call` that binds the child's parameters (Dietterich's ``Navigate(t)`` is one template
with parameter ``t``; ``Get`` lists ``Call("Navigate", {"t": 0})`` ... ``{"t": 3}`` as four
children). Building a :class:`Hierarchy` validates the declaration and expands it into
*nodes*: one node per distinct (template, bound parameters), shared by every parent that calls
it (``Get`` and ``Put`` share the four ``Navigate(t=...)`` nodes and so their tables).

Callables receive the environment state as the agent observes it, plus the node's bound
parameters as a read-only mapping (empty for unparameterised subtasks):

- ``terminal(state, params) -> bool``: the subtask's termination predicate.
- ``abstraction(state, params) -> key``: the state abstraction of the subtask's completion
  function; ``child_abstractions`` overrides it per child (Dietterich abstracts C(i, s, a)
  per child ``a``).
- ``pseudo_reward(state, params) -> float``: Dietterich's R~ for a terminal state ``state``.
- ``available(state, params) -> sequence of bool``: which children may be chosen now, one flag
  per declared child in declaration order.

Keys must be *data*: ints, strs, bools, None and (nested) tuples of them, so that tables can be
saved as JSON (see :mod:`usarteam.maxq.checkpoint`); an agent checks every key the first time
it stores it (:func:`key_problem`), so a float key fails at once, naming the node.

A subtask passes its own parameters on to a child with :class:`Param`: ``OpenDoor(d)`` lists
``Call("Navigate", {"t": Param("d", lambda d: ("door", d))})``, so that ``OpenDoor(d=2)``
calls ``Navigate(t=("door", 2))`` (see ``docs/maxq.md``).

Building a :class:`Hierarchy` checks the whole declaration before anything runs: names,
children (a list, not a string), parameters, cycles, reachability, and that every callable
accepts the arguments it will be called with (``abstraction(state)`` for a primitive,
``(state, params)`` for a subtask's callables); every error is a :class:`HierarchyError`
naming the task.
"""

from __future__ import annotations

import hashlib
import inspect
import json
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from usarteam.maxq.errors import HierarchyError

if TYPE_CHECKING:
    from usarteam.maxq.schedules import Exploration

StateKey = Hashable
"""An abstract state: ints, strs, bools, None and (nested) tuples of them."""
Params = Mapping[str, Any]
"""The bound parameters of a node, e.g. ``{"t": 2}`` for ``Navigate(t=2)``."""

_EMPTY_PARAMS: Mapping[str, Any] = MappingProxyType({})


def constant_key(state: Any) -> StateKey:
    """Abstraction that ignores the state (use when a value is the same everywhere).

    The engine recognises this function and skips calling it.
    """
    return ()


def identity_key(state: Any) -> StateKey:
    """Abstraction that keeps the whole state (which must then be a valid key)."""
    return state


@dataclass(frozen=True)
class Primitive:
    """A primitive action: executed by the environment, valued by V(a, s)."""

    name: str
    """Unique name in the hierarchy."""
    action: Any = None
    """What the environment executes (e.g. an int for Gymnasium); ``None`` means ``name``."""
    abstraction: Callable[[Any], StateKey] = identity_key
    """``state -> key`` for V(a, s). :func:`constant_key` if the reward never depends on the
    state; the default keeps the whole state."""
    value_table: str | None = None
    """Primitives naming the same table share one V(a, s) (and its update counts): for
    interchangeable actions such as "take option k" whose abstraction already says everything
    that matters, so that what is learned for one is learned for all."""

    def __post_init__(self) -> None:
        if self.action is None:
            object.__setattr__(self, "action", self.name)


@dataclass(frozen=True)
class Call:
    """A reference from a subtask to a parameterised child, binding its parameters."""

    task: str
    """Name of the child template."""
    params: Mapping[str, Any] = field(default_factory=dict)
    """Parameter name -> value (data: int, str, bool, None or tuples of them)."""


@dataclass(frozen=True)
class Param:
    """In a :class:`Call`'s ``params``: the calling subtask's own parameter ``name``, passed
    on to the child (mapped by ``fn`` if given).

    ``Subtask("OpenDoor", [Call("Navigate", {"t": Param("d", lambda d: ("door", d))}), ...],
    params=["d"], ...)`` makes ``OpenDoor(d=2)`` call ``Navigate(t=("door", 2))``. The value
    (after ``fn``) must be data like every parameter value.
    """

    name: str
    """A parameter the calling subtask declares."""
    fn: Callable[[Any], Any] | None = None
    """``parent value -> child value``; ``None``: passed on unchanged."""


ChildSpec = str | Call


@dataclass(frozen=True)
class Subtask:
    """A composite task M_i: children, termination, abstraction, optional pseudo-reward."""

    name: str
    """Unique template name (instances of a parameterised subtask get ``name(p=v)``)."""
    children: Sequence[ChildSpec]
    """Child names or :class:`Call` s, in a fixed order (the order of ``available`` masks)."""
    terminal: Callable[[Any, Params], bool]
    """``(state, params) -> bool``: T_i, the termination predicate."""
    abstraction: Callable[[Any, Params], StateKey]
    """``(state, params) -> key`` for C(i, s, a) of every child without its own entry in
    ``child_abstractions``."""
    child_abstractions: Mapping[str, Callable[[Any, Params], StateKey]] = field(
        default_factory=dict
    )
    """Per-child abstraction of C(i, s, a), keyed by child template name or node name."""
    pseudo_reward: Callable[[Any, Params], float] | None = None
    """``(terminal state, params) -> R~``; ``None``: no pseudo-reward, so C~ = C and the engine
    keeps one table."""
    available: Callable[[Any, Params], Sequence[bool]] | None = None
    """``(state, params) -> mask`` over ``children``; ``None``: all children available. A child
    whose termination predicate holds is never available."""
    params: Sequence[str] = ()
    """Parameter names of this template (its arity is ``len(params)``)."""
    coordination: Callable[[tuple[str, ...]], StateKey] | None = None
    """Cooperative extension: if set, the key of C(i, s, a) also holds
    ``coordination(others)``, where ``others`` are the sorted current child names of the other
    agents of the same team group executing this same node (the paper's A_o). Use
    :func:`identity_key` to keep them as they are."""
    exploration: Exploration | None = None
    """Exploration policy for choices in this subtask; ``None``: the agent's default."""
    shared_completions: Sequence[Sequence[str]] = ()
    """Groups of children (template or node names) that share one C(i, s, a) table (and C~,
    and update counts): for interchangeable children such as "take option k" whose
    abstractions already describe the option, where the position ``k`` carries no meaning.
    Each group names at least two children; a child is in one group at most."""


@dataclass(frozen=True)
class Node:
    """One node of an expanded hierarchy: a primitive or a subtask with bound parameters."""

    index: int
    """Position in :attr:`Hierarchy.nodes`."""
    name: str
    """``template`` for unparameterised nodes, else ``template(p=v, ...)``."""
    template: str
    params: Mapping[str, Any]
    is_primitive: bool
    children: tuple[int, ...]
    """Child node indices in declaration order (empty for primitives)."""
    primitive: Primitive | None
    subtask: Subtask | None


MAX_KEY_DEPTH = 32
"""Deepest nesting of tuples in a state key."""


def key_problem(key: Any) -> str | None:
    """Why ``key`` cannot be a state key (``None`` if it can): keys are ints, strs, bools,
    None (numpy integers and bools too) and tuples of them, nested at most
    :data:`MAX_KEY_DEPTH` deep."""
    todo: list[tuple[Any, int]] = [(key, 0)]
    while todo:
        value, depth = todo.pop()
        if isinstance(value, tuple):
            if depth >= MAX_KEY_DEPTH:
                return f"tuples nested deeper than {MAX_KEY_DEPTH}"
            todo.extend((v, depth + 1) for v in value)
        elif not (value is None or isinstance(value, bool | int | str | np.integer | np.bool_)):
            return (
                f"part {value!r} is a {type(value).__name__}; keys hold only ints, strs, bools, "
                "None and tuples of them (round or bin floats, turn lists into tuples)"
            )
    return None


def _check_signature(fn: Any, n_args: int, where: str, what: str) -> None:
    """``fn`` must accept ``n_args`` positional arguments (when its signature is known)."""
    if not callable(fn):
        raise HierarchyError(f"{where}: {what} is not callable, got {fn!r}")
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):  # builtins without a signature: taken on trust
        return
    try:
        sig.bind(*([None] * n_args))
    except TypeError:
        call = "(state)" if n_args == 1 else "(state, params)"
        if what == "coordination":
            call = "(others)"
        raise HierarchyError(
            f"{where}: {what} has the signature {sig} but is called as {what}{call}"
        ) from None


def _check_param_value(value: Any, where: str) -> None:
    if isinstance(value, tuple):
        for item in value:
            _check_param_value(item, where)
        return
    if value is None or isinstance(value, int | str | bool):
        return
    raise HierarchyError(
        f"{where}: parameter value {value!r} of type {type(value).__name__} is not data "
        "(use int, str, bool, None or tuples of them)"
    )


def _instance_name(template: str, params: Mapping[str, Any]) -> str:
    if not params:
        return template
    inner = ", ".join(f"{k}={params[k]!r}" for k in sorted(params))
    return f"{template}({inner})"


class Hierarchy:
    """A validated, expanded MAXQ task hierarchy.

    Args:
        root: Name of the root subtask (it takes no parameters).
        tasks: Every primitive and subtask template of the hierarchy.

    Raises:
        HierarchyError: On duplicate names, unknown children, a composite without children,
            parameter mismatches, cycles, unreachable tasks or bad callables; the message
            names the task and what is wrong.
    """

    def __init__(self, root: str, tasks: Sequence[Primitive | Subtask]) -> None:
        templates: dict[str, Primitive | Subtask] = {}
        for task in tasks:
            if not isinstance(task, Primitive | Subtask):
                raise HierarchyError(
                    f"tasks must be Primitive or Subtask, got {type(task).__name__}: {task!r}"
                )
            if not isinstance(task.name, str) or not task.name:
                raise HierarchyError(f"task name must be a non-empty str, got {task.name!r}")
            if task.name in templates:
                raise HierarchyError(f"duplicate task name {task.name!r}")
            templates[task.name] = task
        if root not in templates:
            raise HierarchyError(f"root {root!r} is not among the tasks {sorted(templates)}")
        if not isinstance(templates[root], Subtask):
            raise HierarchyError(f"root {root!r} must be a Subtask, not a Primitive")
        if templates[root].params:
            raise HierarchyError(
                f"root {root!r} must not take parameters, declares {list(templates[root].params)}"
            )
        for task in templates.values():
            if isinstance(task, Subtask):
                self._check_subtask(task, templates)
            else:
                where = f"primitive {task.name!r}"
                _check_signature(task.abstraction, 1, where, "abstraction")
                if task.value_table is not None and not isinstance(task.value_table, str):
                    raise HierarchyError(
                        f"{where}: value_table must be a str or None, got {task.value_table!r}"
                    )
        self._check_acyclic(root, templates)
        reachable = self._reachable(root, templates)
        unreachable = sorted(set(templates) - reachable)
        if unreachable:
            raise HierarchyError(
                f"tasks {unreachable} are not reachable from root {root!r}: "
                "add them as children or leave them out"
            )
        self._templates = templates
        self._expand(root)

    # -- validation -------------------------------------------------------------------------

    @staticmethod
    def _check_subtask(task: Subtask, templates: Mapping[str, Primitive | Subtask]) -> None:
        where = f"subtask {task.name!r}"
        if isinstance(task.children, str | Call) or not isinstance(task.children, Sequence):
            raise HierarchyError(
                f"{where}: children must be a list of names or Calls, got {task.children!r} "
                f"(write [{task.children!r}] for one child)"
            )
        if len(task.children) == 0:
            raise HierarchyError(f"{where} has no children (a composite task needs at least one)")
        for attr in ("terminal", "abstraction"):
            _check_signature(getattr(task, attr), 2, where, attr)
        for attr in ("pseudo_reward", "available", "coordination"):
            value = getattr(task, attr)
            if value is not None and not callable(value):
                raise HierarchyError(f"{where}: {attr} must be callable or None, got {value!r}")
            if value is not None:
                _check_signature(value, 1 if attr == "coordination" else 2, where, attr)
        if task.exploration is not None and not callable(getattr(task.exploration, "choose", None)):
            raise HierarchyError(
                f"{where}: exploration must be an Exploration policy (EpsilonGreedy, Boltzmann, "
                f"Greedy), got {task.exploration!r}"
            )
        if isinstance(task.params, str) or not all(isinstance(x, str) for x in task.params):
            raise HierarchyError(
                f"{where}: params must be a list of parameter names, got {task.params!r}"
            )
        if len(set(task.params)) != len(task.params):
            raise HierarchyError(f"{where}: duplicate parameter names {list(task.params)}")
        if not isinstance(task.child_abstractions, Mapping):
            raise HierarchyError(
                f"{where}: child_abstractions must be a mapping of child name to callable"
            )
        seen: set[tuple[str, tuple[tuple[str, Any], ...]]] = set()
        child_names: set[str] = set()
        for child in task.children:
            call = Call(child) if isinstance(child, str) else child
            if not isinstance(call, Call):
                raise HierarchyError(f"{where}: child {child!r} must be a name or a Call")
            if call.task not in templates:
                raise HierarchyError(
                    f"{where}: child {call.task!r} is not defined (known: {sorted(templates)})"
                )
            target = templates[call.task]
            declared = set(target.params) if isinstance(target, Subtask) else set()
            given = set(call.params)
            if given != declared:
                raise HierarchyError(
                    f"{where}: child {call.task!r} binds parameters {sorted(given)} but "
                    f"{call.task!r} declares {sorted(declared)}"
                )
            passed = False
            for key, value in call.params.items():
                pw = f"{where}: child {call.task!r} parameter {key!r}"
                if isinstance(value, Param):
                    passed = True
                    if value.name not in task.params:
                        raise HierarchyError(
                            f"{pw}: Param({value.name!r}) but {task.name!r} declares parameters "
                            f"{list(task.params)}"
                        )
                    if value.fn is not None:
                        _check_signature(value.fn, 1, pw, "Param.fn")
                    continue
                _check_param_value(value, pw)
            ident = (call.task, tuple(sorted(call.params.items(), key=lambda kv: kv[0])))
            if ident in seen:
                raise HierarchyError(f"{where}: child {_instance_name(*_unpack(ident))!r} twice")
            seen.add(ident)
            child_names.add(call.task)
            if not passed:
                child_names.add(_instance_name(call.task, call.params))
        grouped: set[str] = set()
        for group in task.shared_completions:
            names = [group] if isinstance(group, str) else list(group)
            if len(names) < 2:
                raise HierarchyError(
                    f"{where}: shared_completions group {names!r} must name at least two "
                    "children (a string is one name: use a list or tuple of names)"
                )
            for name in names:
                if name not in child_names:
                    raise HierarchyError(
                        f"{where}: shared_completions names {name!r}, which is not a child "
                        f"(children: {sorted(child_names)})"
                    )
                if name in grouped:
                    raise HierarchyError(
                        f"{where}: child {name!r} is in more than one shared_completions group"
                    )
                grouped.add(name)
        for name, fn in task.child_abstractions.items():
            if name not in child_names:
                raise HierarchyError(
                    f"{where}: child_abstractions names {name!r}, which is not a child "
                    f"(children: {sorted(child_names)})"
                )
            _check_signature(fn, 2, where, f"child_abstractions[{name!r}]")

    @staticmethod
    def _children_templates(task: Primitive | Subtask) -> list[str]:
        if isinstance(task, Primitive):
            return []
        return [c if isinstance(c, str) else c.task for c in task.children]

    def _check_acyclic(self, root: str, templates: Mapping[str, Primitive | Subtask]) -> None:
        state: dict[str, int] = {}  # 1 = on the DFS path, 2 = done
        path: list[str] = []

        def visit(name: str) -> None:
            state[name] = 1
            path.append(name)
            for child in self._children_templates(templates[name]):
                if state.get(child) == 1:
                    cycle = [*path[path.index(child) :], child]
                    raise HierarchyError(
                        f"subtask {name!r} closes a cycle: {' -> '.join(cycle)} "
                        "(a MAXQ hierarchy must be acyclic)"
                    )
                if child not in state:
                    visit(child)
            path.pop()
            state[name] = 2

        for name in templates:
            if name not in state:
                visit(name)

    def _reachable(self, root: str, templates: Mapping[str, Primitive | Subtask]) -> set[str]:
        seen = {root}
        todo = [root]
        while todo:
            for child in self._children_templates(templates[todo.pop()]):
                if child not in seen:
                    seen.add(child)
                    todo.append(child)
        return seen

    # -- expansion --------------------------------------------------------------------------

    def _expand(self, root: str) -> None:
        index: dict[tuple[str, tuple[tuple[str, Any], ...]], int] = {}
        order: list[tuple[str, Mapping[str, Any]]] = []

        def node_of(template: str, params: Mapping[str, Any]) -> int:
            ident = (template, tuple(sorted(params.items())))
            if ident not in index:
                index[ident] = len(order)
                frozen = MappingProxyType(dict(params)) if params else _EMPTY_PARAMS
                order.append((template, frozen))
            return index[ident]

        node_of(root, {})
        children: list[tuple[int, ...]] = []
        i = 0
        while i < len(order):
            template, own = order[i]
            task = self._templates[template]
            if isinstance(task, Subtask):
                kids = []
                for child in task.children:
                    call = Call(child) if isinstance(child, str) else child
                    kids.append(node_of(call.task, self._bind(template, own, call)))
                children.append(tuple(kids))
            else:
                children.append(())
            i += 1
        nodes = []
        for idx, (template, params) in enumerate(order):
            task = self._templates[template]
            nodes.append(
                Node(
                    index=idx,
                    name=_instance_name(template, params),
                    template=template,
                    params=params,
                    is_primitive=isinstance(task, Primitive),
                    children=children[idx],
                    primitive=task if isinstance(task, Primitive) else None,
                    subtask=task if isinstance(task, Subtask) else None,
                )
            )
        self.nodes: tuple[Node, ...] = tuple(nodes)
        """All nodes; ``nodes[0]`` is the root."""
        self.root: int = 0
        """Index of the root node."""
        self._by_name = {n.name: n.index for n in nodes}

    @staticmethod
    def _bind(parent: str, own: Mapping[str, Any], call: Call) -> dict[str, Any]:
        """A call's parameter values with every :class:`Param` resolved from ``own``."""
        out: dict[str, Any] = {}
        for key, value in call.params.items():
            if isinstance(value, Param):
                where = (
                    f"subtask {_instance_name(parent, own)!r}: child {call.task!r} parameter "
                    f"{key!r}"
                )
                v = own[value.name]
                if value.fn is not None:
                    try:
                        v = value.fn(v)
                    except Exception as exc:
                        raise HierarchyError(
                            f"{where}: Param({value.name!r}).fn({v!r}) raised "
                            f"{type(exc).__name__}: {exc}"
                        ) from None
                _check_param_value(v, where)
                value = v
            out[key] = value
        return out

    # -- queries ----------------------------------------------------------------------------

    def index(self, name: str) -> int:
        """Node index of a node name such as ``"Get"`` or ``"Navigate(t=0)"``.

        Raises:
            HierarchyError: If no node has that name.
        """
        try:
            return self._by_name[name]
        except KeyError:
            raise HierarchyError(
                f"no node named {name!r} in the hierarchy (nodes: {sorted(self._by_name)})"
            ) from None

    def node(self, name: str) -> Node:
        """The node called ``name`` (see :meth:`index`)."""
        return self.nodes[self.index(name)]

    def shared_completions(self, node: int) -> list[list[int]]:
        """Child positions of subtask ``node`` that share one completion table, per group."""
        n = self.nodes[node]
        if n.subtask is None:
            return []
        out = []
        for group in n.subtask.shared_completions:
            names = set(group)
            out.append(
                [
                    k
                    for k, c in enumerate(n.children)
                    if self.nodes[c].name in names or self.nodes[c].template in names
                ]
            )
        return out

    @property
    def names(self) -> list[str]:
        """Node names in node order."""
        return [n.name for n in self.nodes]

    def fingerprint(self) -> dict[str, Any]:
        """Structure as data: per node its name, kind, template, parameter names and children.

        The callables are not part of it. Checkpoints store it so that tables are never loaded
        into a differently shaped hierarchy.
        """
        out = []
        for n in self.nodes:
            params = list(n.subtask.params) if n.subtask is not None else []
            entry: dict[str, Any] = {
                "name": n.name,
                "kind": "primitive" if n.is_primitive else "subtask",
                "template": n.template,
                "params": params,
                "children": [self.nodes[c].name for c in n.children],
                "pseudo_reward": bool(n.subtask is not None and n.subtask.pseudo_reward),
            }
            # Table sharing changes what the tables mean; listed only where used, so that
            # hierarchies without it keep their fingerprints.
            if n.primitive is not None and n.primitive.value_table is not None:
                entry["value_table"] = n.primitive.value_table
            shared = self.shared_completions(n.index)
            if shared:
                entry["shared_completions"] = shared
            out.append(entry)
        return {"root": self.nodes[0].name, "nodes": out}

    def fingerprint_sha256(self) -> str:
        """Hex sha256 of the canonical JSON of :meth:`fingerprint`."""
        text = json.dumps(self.fingerprint(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def __repr__(self) -> str:
        return f"Hierarchy(root={self.nodes[0].name!r}, nodes={len(self.nodes)})"


def _unpack(ident: tuple[str, tuple[tuple[str, Any], ...]]) -> tuple[str, dict[str, Any]]:
    return ident[0], dict(ident[1])


__all__ = [
    "Call",
    "ChildSpec",
    "Hierarchy",
    "Node",
    "Param",
    "Params",
    "Primitive",
    "StateKey",
    "Subtask",
    "constant_key",
    "identity_key",
    "key_problem",
]
