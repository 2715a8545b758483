"""The controller's model: MAXQ tables as a checkpoint file (JSON data, never pickle).

A model is a :mod:`usarteam.maxq.checkpoint` file for the hierarchy of
:func:`usarteam.control.hierarchy.build_hierarchy`, with training metadata (command line,
seeds, primitives, convergence). The pretrained model ships in the package as
``usarteam/data/maxq_team.maxq.json``; ``make model`` reproduces it with ``usarteam train``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from usarteam.files import write_bytes
from usarteam.maxq import Hierarchy, MaxQTables, load_checkpoint
from usarteam.maxq.checkpoint import checkpoint_bytes
from usarteam.maxq.errors import CheckpointError

__all__ = ["SHIPPED_MODEL_NAME", "Model", "load_model", "save_model", "shipped_model_path"]

SHIPPED_MODEL_NAME = "maxq_team.maxq.json"
"""File name of the pretrained model inside ``usarteam/data``."""


@dataclass(frozen=True)
class Model:
    """Loaded tables and their training metadata."""

    tables: MaxQTables
    metadata: dict[str, Any] = field(default_factory=dict)


def shipped_model_path() -> Path:
    """Path of the pretrained model shipped in the package."""
    return Path(str(resources.files("usarteam") / "data" / SHIPPED_MODEL_NAME))


def load_model(path: str | Path, hierarchy: Hierarchy) -> Model:
    """Load a model for ``hierarchy``.

    Raises:
        CheckpointError: If the file is missing, corrupted or made for another hierarchy (the
            message names the file and, for the shipped model, how to rebuild it).
    """
    path = Path(path)
    try:
        ckpt = load_checkpoint(path, hierarchy)
    except CheckpointError as exc:
        if path == shipped_model_path():
            raise CheckpointError(f"{exc} (rebuild the shipped model with `make model`)") from None
        raise
    tables = ckpt.tables.get("default")
    if tables is None:
        tables = next(iter(ckpt.tables.values()))
    return Model(tables=tables, metadata=dict(ckpt.metadata))


def save_model(
    path: str | Path, tables: MaxQTables, metadata: Mapping[str, Any] | None = None
) -> Path:
    """Write a model (a :func:`usarteam.maxq.save_tables` file) through
    :func:`usarteam.files.write_bytes`: the old file or the whole new one, nothing else."""
    path = Path(path)
    return write_bytes(path, checkpoint_bytes(tables, dict(metadata or {}), where=str(path)))
