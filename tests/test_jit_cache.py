"""The kernels' on-disk cache follows every function a kernel compiles in (``usarteam.jit``).

A small two-module kernel package is written to a temporary directory and its caller kernel is
run in fresh subprocesses with their own ``NUMBA_CACHE_DIR``: an unchanged tree loads the cache
(a cache hit, no compilation), and editing only the callee's module (an inlined helper, a
kernel compiled on its own, a constant the caller reads) recompiles the caller with the edit.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from usarteam import jit

pytestmark = pytest.mark.skipif(not jit.available(), reason="numba is not installed")

_CALLEE = """\
import numpy as np
from usarteam import jit

OFFSET = np.array([{offset}, 0.5])


@jit.njit(inline=True)
def helper(x):
    return x + {add}


@jit.njit
def scale(x):
    return x * {factor}
{extra}"""

_CALLER = """\
from kpkg import callee
from kpkg.callee import OFFSET, helper
from usarteam import jit


@jit.njit
def kernel(x):
    return helper(x) + callee.scale(x) + OFFSET[0]
"""

# The same package on numba's own cache (the stamp of the caller's file alone).
_PLAIN_CALLEE = """\
import numba


@numba.njit(cache=True, inline="always")
def helper(x):
    return x + {add}
"""

_PLAIN_CALLER = """\
import numba
from kpkg.callee import helper


@numba.njit(cache=True)
def kernel(x):
    return helper(x) * 2.0
"""

# A kernel calling an intrinsic of another module: the codegen emits the constant.
_INTRINSIC_CALLEE = """\
from numba import types
from numba.extending import intrinsic


@intrinsic
def plus(typingctx, x):
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.fadd(args[0], context.get_constant(types.float64, {add}))

    return sig, codegen
"""

_INTRINSIC_CALLER = """\
from kpkg.callee import plus
from usarteam import jit


@jit.njit
def kernel(x):
    return plus(x) * 2.0
"""

_RUN = """\
import json
from kpkg.caller import kernel
value = kernel(1.0)
print(json.dumps({"value": value, "hits": sum(kernel.stats.cache_hits.values()),
                  "misses": sum(kernel.stats.cache_misses.values())}))
"""


def _write(root: Path, callee: str, caller: str) -> None:
    pkg = root / "kpkg"
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(callee)
    (pkg / "caller.py").write_text(caller)


def _run(root: Path) -> dict[str, float]:
    """The caller kernel's value and cache statistics in a fresh process."""
    env = dict(os.environ)
    env.update(
        NUMBA_CACHE_DIR=str(root / "cache"),
        PYTHONPATH=os.pathsep.join([str(root), *sys.path]),
        PYTHONDONTWRITEBYTECODE="1",  # the edited modules are read from their sources
        USARTEAM_NUMBA="1",
    )
    out = subprocess.run(
        [sys.executable, "-c", _RUN], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _callee(add: str = "1.0", factor: str = "2.0", offset: str = "1.0", extra: str = "") -> str:
    return _CALLEE.format(add=add, factor=factor, offset=offset, extra=extra)


def test_a_callee_edit_recompiles_the_caller_and_an_unchanged_tree_loads(
    tmp_path: Path,
) -> None:
    _write(tmp_path, _callee(), _CALLER)
    # 1 + 1 (helper) + 1 * 2 (scale) + 1 (OFFSET[0])
    assert _run(tmp_path) == {"value": 5.0, "hits": 0, "misses": 1}
    assert _run(tmp_path) == {"value": 5.0, "hits": 1, "misses": 0}
    assert len(list((tmp_path / "cache").rglob("caller.kernel-*.nbi"))) == 1
    # Editing only the callee's module: the inlined helper, the kernel, the constant.
    _write(tmp_path, _callee(add="10.0"), _CALLER)
    assert _run(tmp_path) == {"value": 14.0, "hits": 0, "misses": 1}
    _write(tmp_path, _callee(add="10.0", factor="3.0"), _CALLER)
    assert _run(tmp_path) == {"value": 15.0, "hits": 0, "misses": 1}
    _write(tmp_path, _callee(add="10.0", factor="3.0", offset="4.0"), _CALLER)
    assert _run(tmp_path) == {"value": 18.0, "hits": 0, "misses": 1}
    # A function the caller does not reach, added after the kernels: the cache still loads.
    extra = "\n\ndef unrelated():\n    return 7\n"
    _write(tmp_path, _callee(add="10.0", factor="3.0", offset="4.0", extra=extra), _CALLER)
    assert _run(tmp_path) == {"value": 18.0, "hits": 1, "misses": 0}


def test_numbas_own_stamp_misses_a_callee_edit(tmp_path: Path) -> None:
    """The failure the stamp exists for: numba's cache (stamped with the caller's file only)
    returns the old machine code after an edit of the inlined callee."""
    _write(tmp_path, _PLAIN_CALLEE.format(add="1.0"), _PLAIN_CALLER)
    assert _run(tmp_path)["value"] == 4.0
    _write(tmp_path, _PLAIN_CALLEE.format(add="10.0"), _PLAIN_CALLER)
    assert _run(tmp_path) == {"value": 4.0, "hits": 1, "misses": 0}  # stale: 22.0 is right


def test_an_intrinsics_codegen_edit_recompiles_the_caller(tmp_path: Path) -> None:
    """An intrinsic's machine code comes from its ``codegen``: an edit there alone (in
    another module) is a new stamp; the unchanged tree loads."""
    _write(tmp_path, _INTRINSIC_CALLEE.format(add="1.0"), _INTRINSIC_CALLER)
    assert _run(tmp_path) == {"value": 4.0, "hits": 0, "misses": 1}
    assert _run(tmp_path) == {"value": 4.0, "hits": 1, "misses": 0}
    _write(tmp_path, _INTRINSIC_CALLEE.format(add="10.0"), _INTRINSIC_CALLER)
    assert _run(tmp_path) == {"value": 22.0, "hits": 0, "misses": 1}


def test_the_reach_of_the_fused_and_world_kernels() -> None:
    """The kernels that compile in kernels of other modules are stamped with them."""
    from usarteam.envs import _kernels
    from usarteam.world import sensors, world

    reach = jit.reached(_kernels.map_step_kernel)
    for name in (
        "usarteam.mapping.grid._dijkstra_kernel",
        "usarteam.mapping.grid._frontiers_kernel",
        "usarteam.mapping.team_map._update_kernel",
        "usarteam.mapping.team_map._moves_kernel",
        "usarteam.mapping.team_map._bump_kernel",
        "usarteam.envs._kernels.tail_kernel",
    ):
        assert name in reach
    assert "usarteam.world.sensors._lookup_kernel" in jit.reached(world._advance_kernel)
    assert "usarteam.world.world._command_kernel" in jit.reached(_kernels.command_step_kernel)
    # The inline PCG64's LCG step is an intrinsic: the noise table's kernel covers it.
    assert "usarteam.pcg64._lcg_step" in jit.reached(sensors._ziggurat_f32_kernel)
    # and its block of outputs, an intrinsic whose LLVM code is built by a helper
    assert "usarteam.pcg64._outputs_codegen" in jit.reached(sensors._ziggurat_f32_kernel)
    assert jit.reach_digest(_kernels.map_step_kernel) == jit.reach_digest(
        _kernels.map_step_kernel.py_func
    )


_DIGESTS = """\
import json
from usarteam import jit
from usarteam.envs import _kernels
from usarteam.scene import kernels
from usarteam.world import camera, world

out = {}
for module in (_kernels, kernels, camera, world):
    for name, value in sorted(vars(module).items()):
        if hasattr(value, "py_func") and value.py_func.__module__ == module.__name__:
            out[f"{module.__name__}.{name}"] = jit.reach_digest(value)
print(json.dumps(out))
"""


def test_the_stamps_are_the_same_in_every_process() -> None:
    """The digests of the package's kernels do not depend on the process (string hashing,
    object ids): two processes with other hash seeds give the same ones (else no process
    would ever load another's cache)."""
    digests = []
    for seed in ("1", "2"):
        env = dict(os.environ, PYTHONHASHSEED=seed, USARTEAM_NUMBA="1")
        out = subprocess.run(
            [sys.executable, "-c", _DIGESTS], env=env, capture_output=True, text=True, check=True
        )
        digests.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert len(digests[0]) > 30
    assert digests[0] == digests[1]
