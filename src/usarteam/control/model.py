"""The controller's model: MAXQ tables as a checkpoint file (JSON data, never pickle).

A model is a :mod:`usarteam.maxq.checkpoint` file for the hierarchy of
:func:`usarteam.control.hierarchy.build_hierarchy`, with training metadata (command line,
seeds, primitives, convergence) and the :class:`HierarchyConfig` it was trained with (its
shape and shields: loading it for another configuration is an error). One pretrained model per
named configuration ships in the package (``usarteam/data/maxq_team.maxq.json`` for
``shielded``, ``usarteam/data/maxq_team_paper.maxq.json`` for ``paper``); ``make model``
reproduces both with ``usarteam train``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from usarteam.control.hierarchy import HierarchyConfig
from usarteam.files import write_bytes
from usarteam.maxq import Hierarchy, MaxQTables, load_checkpoint
from usarteam.maxq.checkpoint import checkpoint_bytes, read_metadata
from usarteam.maxq.errors import CheckpointError

__all__ = [
    "SHIPPED_MODEL_NAME",
    "SHIPPED_MODEL_NAMES",
    "Model",
    "load_model",
    "model_config",
    "save_model",
    "shipped_model_path",
]

SHIPPED_MODEL_NAMES: dict[str, str] = {
    "shielded": "maxq_team.maxq.json",
    "paper": "maxq_team_paper.maxq.json",
}
"""File name of each configuration's pretrained model inside ``usarteam/data``."""

SHIPPED_MODEL_NAME = SHIPPED_MODEL_NAMES["shielded"]
"""File name of the shielded configuration's pretrained model."""

_CONFIG_KEY = "hierarchy_config"


@dataclass(frozen=True)
class Model:
    """Loaded tables and their training metadata."""

    tables: MaxQTables
    metadata: dict[str, Any] = field(default_factory=dict)


def shipped_model_path(config: str = "shielded") -> Path:
    """Path of the pretrained model of configuration ``config`` shipped in the package.

    Raises:
        ValueError: If no model ships for ``config``.
    """
    name = SHIPPED_MODEL_NAMES.get(config)
    if name is None:
        raise ValueError(
            f"no shipped model for configuration {config!r}; shipped: {sorted(SHIPPED_MODEL_NAMES)}"
        )
    return Path(str(resources.files("usarteam") / "data" / name))


def _recorded_config(path: Path, metadata: dict[str, Any], hint: str) -> Any:
    """The hierarchy configuration a model's metadata records, or a CheckpointError."""
    recorded = metadata.get(_CONFIG_KEY)
    if recorded is None:
        raise CheckpointError(
            f"{path}: the model records no hierarchy configuration (metadata "
            f"{_CONFIG_KEY!r}): it was written by an older trainer; retrain it{hint}"
        )
    return recorded


def model_config(path: str | Path) -> HierarchyConfig:
    """The hierarchy configuration a model file was trained with (what to build the
    controller with before loading the file's tables).

    Raises:
        CheckpointError: If the file is not a readable model or records no configuration.
    """
    path = Path(path)
    recorded = _recorded_config(path, read_metadata(path), "")
    if not isinstance(recorded, dict):
        raise CheckpointError(f"{path}: corrupted: {_CONFIG_KEY!r} is not an object")
    try:
        return HierarchyConfig.from_identity(recorded)
    except ValueError as exc:
        raise CheckpointError(f"{path}: {exc}") from None


def load_model(path: str | Path, hierarchy: Hierarchy, config: HierarchyConfig) -> Model:
    """Load a model for ``hierarchy``, built from ``config``.

    Raises:
        CheckpointError: If the file is missing, corrupted, made for another hierarchy or
            trained with another configuration (shape or shields); the message names the file
            and, for a shipped model, how to rebuild it.
    """
    path = Path(path)
    shipped = path in {shipped_model_path(n) for n in SHIPPED_MODEL_NAMES}
    hint = " (rebuild the shipped models with `make model`)" if shipped else ""
    try:
        ckpt = load_checkpoint(path, hierarchy)
    except CheckpointError as exc:
        if shipped:
            raise CheckpointError(f"{exc}{hint}") from None
        raise
    recorded = _recorded_config(path, ckpt.metadata, hint)
    want = config.identity()
    if recorded != want:
        raise CheckpointError(
            f"{path}: the model was trained with hierarchy configuration {recorded}, not "
            f"{want}; load it with that configuration or retrain{hint}"
        )
    tables = ckpt.tables.get("default")
    if tables is None:
        tables = next(iter(ckpt.tables.values()))
    return Model(tables=tables, metadata=dict(ckpt.metadata))


def save_model(
    path: str | Path,
    tables: MaxQTables,
    config: HierarchyConfig,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write a model (a :func:`usarteam.maxq.save_tables` file) through
    :func:`usarteam.files.write_bytes` (the old file or the whole new one, nothing else),
    recording the hierarchy configuration ``config`` it was trained with."""
    path = Path(path)
    meta = {**dict(metadata or {}), _CONFIG_KEY: config.identity()}
    return write_bytes(path, checkpoint_bytes(tables, meta, where=str(path)))
