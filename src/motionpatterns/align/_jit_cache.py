"""Cache tslearn's numba kernels on disk.

tslearn compiles its DTW kernels with numba on first use in every process (about
7 s here) and does not ask numba to cache them. Enabling numba's own file cache on
those dispatchers makes later processes load the compiled code instead; numba
keys the cache on the source file and the CPU, and recompiles when either changes.

Some of the kernels (``_njit_dtw``, ``_njit_dtw_path``, the mask functions) are
closures made by factory functions, and numba keys a closure's cache entry on its
pickled cell contents. Those cells hold other dispatchers, which pickle with a
random per-process id, so every process wrote a new entry and none was ever
found: about 3.5 s of compiling in every process that aligned trials. Their key
here hashes a captured dispatcher by its module, name and bytecode instead
(:func:`_stable_index_key`), as numba keys a plain function by its bytecode.
"""

from __future__ import annotations

import hashlib
import sys
import types
from typing import Any


def _stable_cell(value: Any) -> Any:
    """A closure cell's value with each dispatcher replaced by a stable description."""
    from numba.core.dispatcher import Dispatcher

    if isinstance(value, Dispatcher):
        func = value.py_func
        return (
            "numba-dispatcher",
            func.__module__,
            func.__qualname__,
            hashlib.sha256(func.__code__.co_code).hexdigest(),
            tuple(_stable_cell(c.cell_contents) for c in func.__closure__ or ()),
        )
    return value


def _stable_index_key(self: Any, sig: Any, codegen: Any) -> tuple:
    """numba's ``Cache._index_key`` with the closure cells made stable across processes."""
    from numba.core.serialize import dumps

    func = self._py_func
    cells = tuple(_stable_cell(c.cell_contents) for c in func.__closure__ or ())
    return (
        sig,
        codegen.magic_tuple(),
        (
            hashlib.sha256(func.__code__.co_code).hexdigest(),
            hashlib.sha256(dumps(cells)).hexdigest(),
        ),
    )


def enable_tslearn_jit_cache() -> int:
    """Turn on numba's file cache for every compiled function of tslearn's metrics.

    Returns the number of functions for which caching was enabled (0 when numba's
    dispatcher type is unavailable).
    """
    try:
        from numba.core.registry import CPUDispatcher
    except ImportError:  # pragma: no cover - numba is a tslearn dependency
        return 0
    import tslearn.metrics  # noqa: F401  (loads the kernel modules)

    n = 0
    for name, module in list(sys.modules.items()):
        if not name.startswith("tslearn.metrics") or module is None:
            continue
        for obj in list(vars(module).values()):
            if isinstance(obj, CPUDispatcher) and obj._cache.__class__.__name__ == "NullCache":
                try:
                    obj.enable_caching()
                except Exception:
                    continue
                if obj.py_func.__closure__:
                    obj._cache._index_key = types.MethodType(_stable_index_key, obj._cache)
                n += 1
    return n
