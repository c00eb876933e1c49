"""The nutpie model compiled from PyTensor's Numba cache (model/compiled.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import special

from motionpatterns.model import TaskModel
from motionpatterns.model.compiled import compile_model, digamma
from motionpatterns.model.synthetic import simulate_tasks


@given(st.floats(min_value=1e-300, max_value=1e12, allow_nan=False))
@settings(max_examples=300, deadline=None)
def test_digamma_matches_scipy_for_positive_arguments(x: float) -> None:
    # the model's arguments: concentrations and counts plus concentrations
    assert digamma(x) == pytest.approx(special.psi(x), rel=1e-13, abs=1e-13)


@given(st.floats(min_value=-50.0, max_value=0.0, allow_nan=False))
@settings(max_examples=200, deadline=None)
def test_digamma_reflection_for_negative_arguments(x: float) -> None:
    # within 1e-6 of a pole pi x itself has lost the digits that tan(pi x) needs
    assume(abs(x - round(x)) > 1e-6)
    expected, got = special.psi(x), digamma(x)
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_digamma_special_values() -> None:
    assert digamma(0.0) == -np.inf
    assert np.isnan(digamma(-3.0))
    assert np.isnan(digamma(np.nan))
    assert digamma(1.0) == pytest.approx(-np.euler_gamma, rel=1e-15)
    assert digamma(1e-8) == pytest.approx(special.psi(1e-8), rel=1e-14)


def _sampler_model(seed: int = 0, n_time: int = 60):
    data, _ = simulate_tasks(
        seed=seed, n_tasks=1, n_phases=3, n_directions=9, n_trials=5, n_time=n_time
    )
    ds = next(iter(data.values()))
    lib = TaskModel(sampler_config={"sampler": "nutpie"}, name="compiled")
    packed = lib._pack(ds)
    return lib, packed, lib._build(packed, None)


def _pymc_logp(model, compiled, x: np.ndarray) -> tuple[float, np.ndarray]:
    names, slices, shapes = compiled.shape_info
    point = {
        n: x[sl].reshape(sh)
        for n, sl, sh in zip(names, slices, shapes, strict=True)
        if n in {v.name for v in model.value_vars}
    }
    logp = model.compile_logp()(point)
    grad = model.compile_dlogp()(point)
    return float(logp), np.asarray(grad)


@pytest.mark.slow
def test_callback_equals_the_pymc_log_density_and_follows_new_data(rng) -> None:
    _, _, model = _sampler_model()
    compiled = compile_model(model)
    x0 = compiled.initial_point_func(1)
    assert x0.shape == (compiled.n_dim,)
    for _ in range(3):
        x = x0 + 0.3 * rng.standard_normal(x0.size)
        logp, grad = compiled.point_logp(x)
        ref_logp, ref_grad = _pymc_logp(model, compiled, x)
        assert logp == pytest.approx(ref_logp, rel=1e-9)
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-8, atol=1e-8)
    # the same compiled callback on other data of the same sizes (other trial lengths)
    lib2, packed2, model2 = _sampler_model(seed=3, n_time=90)
    values = lib2._data_values(packed2)
    swapped = compiled.with_data(
        coords=lib2._coords(packed2),
        **{k: v for k, v in values.items() if k in compiled.shared_data},
    )
    logp, grad = swapped.point_logp(x0)
    ref_logp, ref_grad = _pymc_logp(model2, compiled, x0)
    assert logp != pytest.approx(compiled.point_logp(x0)[0])
    assert logp == pytest.approx(ref_logp, rel=1e-9)
    np.testing.assert_allclose(grad, ref_grad, rtol=1e-8, atol=1e-8)
    # a non-finite density is an error, not a number
    with pytest.raises(FloatingPointError):
        compiled.point_logp(np.full_like(x0, 1e300))


_CHILD = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, {tests!r})
    from test_compiled import _sampler_model
    from motionpatterns.model.compiled import compile_model
    import pytensor
    _, _, model = _sampler_model(seed=int(sys.argv[1]))
    compiled = compile_model(model)
    print(json.dumps({{
        "logp_hits": compiled.compiled_logp_func.cache_hits,
        "expand_hits": compiled.compiled_expand_func.cache_hits,
    }}))
    """
)


@pytest.mark.slow
def test_a_new_process_loads_the_compiled_model_from_the_cache(
    tmp_path: Path, compile_cache: Path
) -> None:
    # this process compiles (or loads) the structure; a new process with other
    # data of the same sizes must then load both callbacks from the disk cache
    compile_model(_sampler_model()[2])
    script = tmp_path / "child.py"
    script.write_text(_CHILD.format(tests=str(Path(__file__).parent)))
    proc = subprocess.run(
        [sys.executable, str(script), "5"],
        capture_output=True,
        text=True,
        env=dict(os.environ),
        check=False,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    hits = json.loads(proc.stdout.strip().splitlines()[-1])
    assert hits == {"logp_hits": 1, "expand_hits": 1}
    cached = [p.name for p in (compile_cache / "numba").iterdir()]
    assert any(name.startswith("string.motionpatterns_logp") for name in cached)
