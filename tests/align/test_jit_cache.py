"""tslearn's numba kernels cached on disk (align/_jit_cache.py)."""

from __future__ import annotations

import pytest

_CHILD = """
import json
import numpy as np
import motionpatterns.align.core  # enables the cache
from tslearn.metrics import cdist_dtw, dtw_path
from tslearn.metrics._dtw import _njit_dtw, _njit_dtw_path

rng = np.random.default_rng(0)
a, b = rng.normal(size=(30, 3)), rng.normal(size=(40, 3))
dtw_path(a, b)
cdist_dtw([a, b])
print(json.dumps({
    "closures": [bool(f.py_func.__closure__) for f in (_njit_dtw, _njit_dtw_path)],
    "hits": [sum(f.stats.cache_hits.values()) for f in (_njit_dtw, _njit_dtw_path)],
    "misses": [sum(f.stats.cache_misses.values()) for f in (_njit_dtw, _njit_dtw_path)],
}))
"""


@pytest.mark.slow
def test_a_new_process_loads_tslearns_closure_kernels_from_the_cache(new_process) -> None:
    # the DTW kernels are closures whose cells hold other dispatchers: numba's own
    # cache key changed in every process, so they were compiled in every process
    first, second = new_process(_CHILD), new_process(_CHILD)
    assert first["closures"] == [True, True]
    assert first["hits"] == [0, 0] and min(first["misses"]) >= 1
    assert second["hits"] == first["misses"] and second["misses"] == [0, 0]
