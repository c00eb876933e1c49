"""Cache tslearn's numba kernels on disk.

tslearn compiles its DTW kernels with numba on first use in every process (about
7 s here) and does not ask numba to cache them. Enabling numba's own file cache on
those dispatchers makes later processes load the compiled code instead; numba
keys the cache on the source file and the CPU, and recompiles when either changes.
"""

from __future__ import annotations

import sys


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
                n += 1
    return n
