"""Keep numba's disk cache of a kernel module fresh when a file it depends on changes.

numba's disk cache (``cache=True``) stamps each cached function with the modification time and
size of *its own* source file (``numba.core.caching.IndexDataCacheFile``: the index holds the
stamp, and a different stamp makes the entry stale). A kernel that calls or inlines a jitted
function of another file compiles that function's code into its own cached machine code, so an
edit of the callee's file leaves the caller running stale code until the caller's file changes.
The published kernels avoid that by living in one file (:mod:`._kernels`).

:func:`guard` lifts the restriction for a module split by concern: called at the end of the
module, it computes one SHA-256 over the source bytes of the module and of every module its
kernels can reach (the modules of the jitted functions and intrinsics it names, the modules it
imports from the same package, and any listed explicitly), and folds that digest into the source
stamp of each of the module's cached dispatchers. numba then compares the combined stamp with
the one in its index, so any change of any dependency's bytes makes the entry stale and the
kernel recompiles (and is saved under the new stamp; other source versions keep their own
index entries, no file is deleted). Nothing else of numba's cache changes.

The stamp lives in numba's private ``Dispatcher._cache._cache_file._source_stamp``. If a numba
version lacks it, :func:`guard` switches the module's disk cache off (``NullCache``) with a
warning rather than risk stale code.
"""

from __future__ import annotations

import hashlib
import sys
import types
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path

from numba.core import caching
from numba.core.dispatcher import Dispatcher
from numba.core.extending import _Intrinsic


def _module_of(obj: object) -> types.ModuleType | None:
    """The module defining a jitted function, an intrinsic or a module itself (else None)."""
    if isinstance(obj, types.ModuleType):
        return obj
    if isinstance(obj, Dispatcher):
        name = getattr(obj.py_func, "__module__", None)
    elif isinstance(obj, _Intrinsic):
        name = getattr(obj._defn, "__module__", None)
    else:
        return None
    return sys.modules.get(name) if name else None


def dependencies(
    namespace: Mapping[str, object], extra: Iterable[types.ModuleType] = ()
) -> list[Path]:
    """Source files whose bytes the cached kernels of ``namespace`` depend on, sorted.

    The module's own file, the files of the modules of every jitted function and intrinsic it
    names, of every module object it holds that belongs to the same top-level package, and of
    ``extra``.
    """
    package = str(namespace["__name__"]).split(".")[0]
    files = {Path(str(namespace["__file__"])).resolve()}
    for obj in (*namespace.values(), *extra):
        mod = _module_of(obj)
        if mod is None or not getattr(mod, "__file__", None):
            continue
        if isinstance(obj, types.ModuleType) and mod.__name__.split(".")[0] != package:
            continue  # numpy, math, numba: their versions are in numba's own cache key
        files.add(Path(str(mod.__file__)).resolve())
    return sorted(files)


def digest(files: Iterable[Path]) -> str:
    """SHA-256 over the files' paths' names and bytes, in the given order."""
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(b"\0")
        h.update(f.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def cached_dispatchers(namespace: Mapping[str, object]) -> list[Dispatcher]:
    """The disk-cached jitted functions defined in ``namespace``'s module."""
    name = namespace["__name__"]
    return [
        obj
        for obj in namespace.values()
        if isinstance(obj, Dispatcher)
        and obj.py_func.__module__ == name
        and not isinstance(getattr(obj, "_cache", None), caching.NullCache)
    ]


def guard(namespace: dict[str, object], extra: Iterable[types.ModuleType] = ()) -> str:
    """Fold the dependency digest into the cache stamp of every cached kernel of a module.

    Call it once at the end of the module, before any kernel runs: ``guard(globals())``.

    Parameters
    ----------
    namespace : dict
        The module's ``globals()``.
    extra : iterable of module
        Further modules the kernels depend on that the namespace does not name.

    Returns
    -------
    str
        The digest (also stored as ``namespace["_CACHE_DIGEST"]``).
    """
    files = dependencies(namespace, extra)
    value = digest(files)
    for disp in cached_dispatchers(namespace):
        try:
            cache_file = getattr(disp, "_cache")._cache_file  # noqa: B009 (private, typed Any)
            stamp = cache_file._source_stamp
        except AttributeError:  # pragma: no cover - a numba without these internals
            warnings.warn(
                f"numba {caching.numba.__version__}: no source stamp to extend; the disk cache "
                f"of {namespace['__name__']} is off",
                RuntimeWarning,
                stacklevel=2,
            )
            for d in cached_dispatchers(namespace):
                setattr(d, "_cache", caching.NullCache())  # noqa: B010
            break
        base = stamp[0] if isinstance(stamp, tuple) and stamp and stamp[-1] == "deps" else stamp
        cache_file._source_stamp = (base, value, "deps")
    namespace["_CACHE_DIGEST"] = value
    namespace["_CACHE_DEPENDENCIES"] = tuple(str(f) for f in files)
    return value
