"""numba's disk cache across files (kinematics._cache_guard): an edit of a callee's file makes a
guarded caller recompile, an unguarded one keeps running the stale machine code."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from contirob_gym.kinematics import _cache_guard, _tangent

CALLEE = """
import numba

@numba.njit(cache=True, inline="always")
def bump(x):
    return x + {step}
"""

CALLER = """
import numba
from demo import callee

@numba.njit(cache=True)
def twice(x):
    return 2.0 * callee.bump(x)

{guard}
"""

RUN = """
import demo.caller as c
v = c.twice(1.0)
print(v, c.twice.stats.cache_hits.get(c.twice.signatures[0], 0))
"""


def _run(root: Path, cache: Path) -> tuple[float, int]:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(root)}
    out = subprocess.run(
        [sys.executable, "-c", RUN], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    return float(out[0]), int(out[1])


def _package(root: Path, guarded: bool) -> None:
    pkg = root / "demo"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "callee.py").write_text(CALLEE.format(step="1.0"))
    guard = (
        "from contirob_gym.kinematics import _cache_guard\n_cache_guard.guard(globals())"
        if guarded
        else ""
    )
    (pkg / "caller.py").write_text(textwrap.dedent(CALLER.format(guard=guard)))


@pytest.mark.slow
@pytest.mark.parametrize("guarded", [True, False])
def test_callee_edit_recompiles_the_guarded_caller(tmp_path, guarded):
    root, cache = tmp_path / "src", tmp_path / "cache"
    _package(root, guarded)
    assert _run(root, cache) == (4.0, 0)  # compiled and saved
    assert _run(root, cache) == (4.0, 1)  # loaded from the disk cache
    (root / "demo" / "callee.py").write_text(CALLEE.format(step="2.0"))  # edit the callee only
    value, hits = _run(root, cache)
    if guarded:
        assert (value, hits) == (6.0, 0)  # the stale entry was not used: recompiled
        assert _run(root, cache) == (6.0, 1)  # and cached under the new stamp
    else:
        assert (value, hits) == (4.0, 1)  # numba alone runs the stale code (the problem)


def test_tangent_module_depends_on_the_kernels_file():
    deps = {Path(p).name for p in _tangent._CACHE_DEPENDENCIES}
    assert {"_tangent.py", "_kernels.py"} <= deps
    assert _tangent._CACHE_DIGEST == _cache_guard.digest(
        [Path(p) for p in _tangent._CACHE_DEPENDENCIES]
    )
    for disp in _cache_guard.cached_dispatchers(vars(_tangent)):
        stamp = disp._cache._cache_file._source_stamp
        assert stamp[1:] == (_tangent._CACHE_DIGEST, "deps")


def test_every_jitted_callee_is_a_dependency():
    """Each jitted function or intrinsic the module names lives in a hashed file."""
    deps = set(_tangent._CACHE_DEPENDENCIES)
    for obj in vars(_tangent).values():
        mod = _cache_guard._module_of(obj)
        if mod is not None and mod.__name__.startswith("contirob_gym"):
            assert str(Path(mod.__file__).resolve()) in deps, mod.__name__
