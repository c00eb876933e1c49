"""The sampler's log density written out in Numba (model/density.py)."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import special

from motionpatterns.model import TaskLibrary
from motionpatterns.model.density import digamma, expand, sampler_model
from motionpatterns.model.parameterisation import (
    conc_noncentered,
    model_coords,
    theta_noncentered,
    trial_noncentered,
)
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


def _library(model_config=None, seed: int = 0, n_tasks: int = 2):
    data, _ = simulate_tasks(
        seed=seed, n_tasks=n_tasks, n_phases=3, n_directions=9, n_trials=4, n_time=60
    )
    lib = TaskLibrary(model_config=model_config, name="density")
    return lib, lib._pack(data)


def _compiled(lib: TaskLibrary, packed, fixed=None):
    """The kernel of this model and data (what ``fit`` hands nutpie)."""
    coords = model_coords(lib.model_config, packed)
    return sampler_model(lib._data_values(packed, fixed), lib.model_config, coords)


def _compare(lib: TaskLibrary, packed, fixed, rng: np.random.Generator) -> None:
    """The kernel's log density and gradient against PyMC's, at jittered points."""
    model = lib._build(packed, fixed)
    compiled = _compiled(lib, packed, fixed)
    names = [v.name for v in model.value_vars]
    assert sorted(names) == sorted(b[0] for b in compiled.blocks)
    # the graph's value, not its C code, is compared: PyTensor's Python linker compiles
    # in seconds where C takes a minute per parameterisation on a fresh machine
    logp_fn = model.compile_logp(mode="FAST_COMPILE")
    dlogp_fn = model.compile_dlogp(mode="FAST_COMPILE")
    x0 = compiled.initial_point_func(1)
    assert x0.shape == (compiled.n_dim,)
    for _ in range(3):
        x = x0 + 0.5 * rng.standard_normal(x0.size)
        point = compiled.point_dict(x)
        ref_grad_flat, parts, at = np.asarray(dlogp_fn(point)), {}, 0
        for name in names:
            parts[name] = ref_grad_flat[at : at + point[name].size]
            at += point[name].size
        ref_grad = np.concatenate([parts[b[0]] for b in compiled.blocks])
        logp, grad = compiled.point_logp(x)
        assert logp == pytest.approx(float(logp_fn(point)), rel=1e-9)
        np.testing.assert_allclose(grad, ref_grad, rtol=1e-7, atol=1e-7)


@pytest.mark.slow
@pytest.mark.parametrize(
    "model_config",
    [
        {},
        {"likelihood": "student_t", "theta_parameterization": "centered"},
        {"trial_parameterization": "centered", "segments_per_phase": 2},
        {"trial_parameterization": "noncentered", "theta_parameterization": "noncentered"},
        {"likelihood": "student_t", "trial_parameterization": "noncentered", "continuity": "C0"},
    ],
    ids=[
        "default",
        "student-centred",
        "centred-trials-2-segments",
        "noncentred-trials-and-theta",
        "student-noncentred-trials-C0",
    ],
)
def test_kernel_equals_the_pymc_log_density(model_config, rng) -> None:
    lib, packed = _library(model_config)
    _compare(lib, packed, None, rng)


def test_the_compared_models_cover_every_parameterisation_branch() -> None:
    """Centred and non-centred entries of theta, conc and the trial coefficients all occur."""
    seen: dict[str, set[float]] = {"theta": set(), "conc": set(), "trial": set()}
    for cfg in (
        {},
        {"theta_parameterization": "centered", "trial_parameterization": "centered"},
        {"trial_parameterization": "noncentered", "theta_parameterization": "noncentered"},
    ):
        lib, packed = _library(cfg)
        mc = lib.model_config
        for kind in ("dir", "ori"):
            seen["theta"] |= set(np.unique(theta_noncentered(mc, packed, kind)).tolist())
            seen["conc"] |= set(np.unique(conc_noncentered(mc, packed, kind)).tolist())
        seen["trial"] |= set(np.unique(trial_noncentered(mc, packed)).tolist())
    assert seen == {"theta": {0.0, 1.0}, "conc": {0.0, 1.0}, "trial": {0.0, 1.0}}


@pytest.mark.slow
def test_kernel_with_fixed_shared_hyperparameters(rng) -> None:
    # the model of add_task: base, kappa0 and conc_mu are data, not free variables
    lib, packed = _library(n_tasks=1, seed=4)
    n_phase = len(packed.coords["phase"])
    fixed = {}
    for kind, n_feat in (("dir", 9), ("ori", 3)):
        base = rng.dirichlet(np.ones(n_feat), size=n_phase)
        fixed.update({f"base_{kind}": base, f"kappa0_{kind}": 17.0, f"conc_mu_{kind}": 2.1})
    _compare(lib, packed, fixed, rng)


def test_a_non_finite_density_is_an_error() -> None:
    lib, packed = _library(n_tasks=1)
    compiled = _compiled(lib, packed)
    x0 = compiled.initial_point_func(0)
    assert np.isfinite(compiled.point_logp(x0)[0])
    with pytest.raises(FloatingPointError):
        compiled.point_logp(np.full_like(x0, 1e300))


def test_expand_exponentiates_the_log_transformed_blocks() -> None:
    lib, packed = _library(n_tasks=1)
    compiled = _compiled(lib, packed)
    x = np.linspace(-1.0, 1.0, compiled.n_dim)
    out = np.empty(compiled.n_expanded)
    expand(x, compiled.ints, out)
    names, slices, _ = compiled.shape_info
    for (block, _, _, is_log), name, sl in zip(compiled.blocks, names, slices, strict=True):
        np.testing.assert_allclose(out[sl], np.exp(x[sl]) if is_log else x[sl], rtol=1e-15)
        assert name == block.removesuffix("_log__")
    assert {"kappa0_dir", "conc_dir_raw", "traj_noise_sd_z"} <= set(names)


_CHILD = textwrap.dedent(
    """
    import json
    from motionpatterns.model.density import callbacks
    logp, expand = callbacks()
    print(json.dumps({"logp_hits": logp.cache_hits, "expand_hits": expand.cache_hits}))
    """
)


@pytest.mark.slow
def test_a_new_process_loads_the_kernel_from_the_disk_cache(new_process) -> None:
    # the first process with an empty cache folder compiles, the second loads
    hits = [new_process(_CHILD) for _ in range(2)]
    assert hits == [{"logp_hits": 0, "expand_hits": 0}, {"logp_hits": 1, "expand_hits": 1}]
