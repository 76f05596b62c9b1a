"""The machine a result was computed on: what decides its last bits (docs/design.md §6).

numpy and numba pick their SIMD code paths from the CPU's features at run time (numpy's dispatch,
``NPY_DISABLE_CPU_FEATURES``) and at compile time (numba's target CPU, ``NUMBA_CPU_NAME`` /
``NUMBA_CPU_FEATURES``), and the libraries' versions change code paths too. Two machines with the
same :func:`fingerprint` compute the same bits; across different ones, results agree only within
the tolerances docs/design.md §6 states. Dataset builds record it in their manifest, and the
checks that compare a rebuild with a shipped file compare bytes only when it matches.
"""

from __future__ import annotations

import importlib
import platform
import sys
from importlib import metadata
from typing import Any

#: Keys of :func:`fingerprint` that are descriptive only (two CPU models with the same features
#: and library versions compute the same bits).
DESCRIPTIVE = ("cpu_model",)
#: Packages whose versions are part of the fingerprint.
PACKAGES = ("numpy", "scipy", "numba", "llvmlite")
#: Distributions whose versions are stored with every run and training record.
VERSIONED = ("contirob-gym", "numpy", "scipy", "numba", "pymoo", "cma", "gymnasium",
             "stable-baselines3", "torch", "PyYAML", "ray")  # fmt: skip


def package_versions() -> dict[str, str]:
    """Python and the versions of :data:`VERSIONED` (``"not installed"`` when missing)."""
    out = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _numpy_features() -> list[str]:
    """numpy's enabled CPU features (after ``NPY_DISABLE_CPU_FEATURES``)."""
    try:
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:  # numpy < 2
        umath = importlib.import_module("numpy.core._multiarray_umath")
    features: dict[str, bool] = umath.__cpu_features__
    return sorted(name for name, on in features.items() if on)


def _numba_target() -> tuple[str, str]:
    """numba's target CPU name and features (its overrides, else the host's)."""
    ll: Any = importlib.import_module("llvmlite.binding")
    config: Any = importlib.import_module("numba.core.config")
    name = config.CPU_NAME or ll.get_host_cpu_name()
    features = config.CPU_FEATURES
    if features is None:
        features = ll.get_host_cpu_features().flatten()
    return str(name), str(features)


def fingerprint() -> dict[str, Any]:
    """What decides the last bits of this process's numerics.

    Returns
    -------
    dict
        ``machine`` (e.g. ``x86_64``), ``cpu_model`` (descriptive), ``numpy_cpu_features``
        (the enabled ones, sorted), ``numba_cpu`` and ``numba_cpu_features`` (numba's compile
        target), ``python`` and the versions of :data:`PACKAGES`.
    """
    numba_cpu, numba_features = _numba_target()
    out: dict[str, Any] = {
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "numpy_cpu_features": _numpy_features(),
        "numba_cpu": numba_cpu,
        "numba_cpu_features": numba_features,
        "python": ".".join(map(str, sys.version_info[:3])),
    }
    for name in PACKAGES:
        out[name] = metadata.version(name)
    return out


def same_platform(recorded: dict[str, Any] | None, current: dict[str, Any] | None = None) -> bool:
    """Whether ``recorded`` (a :func:`fingerprint`) matches ``current`` (default: this process)
    in everything but the descriptive keys; ``False`` when nothing was recorded."""
    if not recorded:
        return False
    current = fingerprint() if current is None else current

    def key(fp: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in fp.items() if k not in DESCRIPTIVE}

    return key(recorded) == key(current)
