"""The task model's API: configuration, errors, predictive draws, relevance, new tasks."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pytest
import xarray as xr

from motionpatterns.dims import SAMPLER_GROUP
from motionpatterns.errors import InputError
from motionpatterns.model import (
    DEFAULT_MODEL_CONFIG,
    ConvergenceWarning,
    NotFittedError,
    TaskLibrary,
    TaskModel,
    diagnostics,
    feature_relevance,
    is_sampler_coordinate,
    load,
    model_quantities,
    plot_relevance,
)
from motionpatterns.model.diagnostics import check_convergence
from motionpatterns.model.relevance import relevance_dataset
from motionpatterns.model.synthetic import simulate_tasks


def test_config_merged_and_unknown_key_refused() -> None:
    lib = TaskLibrary(model_config={"segments_per_phase": 2})
    assert lib.model_config["segments_per_phase"] == 2
    assert lib.model_config["continuity"] == DEFAULT_MODEL_CONFIG["continuity"]
    with pytest.raises(InputError, match="unknown"):
        TaskLibrary(sampler_config={"drawz": 3})
    for thin in (0, 1.5, True, "2"):
        with pytest.raises(InputError, match="thin must be a whole number"):
            TaskLibrary(sampler_config={"thin": thin})


@pytest.mark.slow
def test_thinned_draws_are_kept_and_reported(recovery_fits) -> None:
    data, _ = simulate_tasks(seed=6, n_trials=3, n_time=20)
    sampler = recovery_fits[0][0].sampler_config["sampler"]  # the kernel compiled already
    config = {"sampler": sampler, "draws": 41, "thin": 4, "tune": 50, "check_convergence": False}
    lib = TaskLibrary(sampler_config=config)
    lib.fit(data, random_seed=0)
    assert lib.posterior.sizes["draw"] == 11  # draws 0, 4, ..., 40
    assert lib.fit_groups[SAMPLER_GROUP].sizes["draw"] == 11
    assert lib.fit_groups["sample_stats"].sizes["draw"] == 11
    assert lib.last_diagnostics is not None and lib.last_diagnostics["draws"] == 11


def test_not_fitted_errors() -> None:
    lib = TaskModel(name="t")
    for attr in ("idata", "posterior", "tasks", "model"):
        with pytest.raises(NotFittedError, match="not fitted"):
            getattr(lib, attr)


def test_build_model_coords() -> None:
    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=10)
    model = TaskLibrary(model_config={"segments_per_phase": 2}).build_model(data)
    for dim in ("task", "phase", "direction", "orientation", "segment", "axis", "trial"):
        assert dim in model.coords
    assert len(model.coords["segment"]) == 6
    assert len(model.coords["trial"]) == 6


def test_input_errors() -> None:
    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=10)
    bad = dict(data)
    bad["task1"] = data["task1"].drop_vars("counts_ori")
    with pytest.raises(InputError, match="task1"):
        TaskLibrary().build_model(bad)
    neg = data["task0"].copy()
    neg["counts_dir"] = -neg["counts_dir"]
    with pytest.raises(InputError, match="non-negative"):
        TaskModel().build_model(neg)


def test_position_only_data_without_orientation() -> None:
    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=10, n_orientations=None)
    model = TaskLibrary().build_model(data)
    assert "counts_ori" not in model.named_vars
    assert "counts_dir" in model.named_vars


def test_convergence_warning_class() -> None:
    report = {
        "rhat_max": 1.2,
        "rhat_var": "x",
        "ess_bulk_min": 10.0,
        "ess_bulk_var": "x",
        "divergences": 3,
    }
    with pytest.warns(ConvergenceWarning, match="r-hat"):
        problems = check_convergence(report)
    assert len(problems) == 3
    assert issubclass(ConvergenceWarning, UserWarning)


@pytest.mark.slow
def test_fit_groups_and_diagnostics(recovery_fits) -> None:
    lib, _ = recovery_fits[0]
    idata = lib.idata
    for group in ("posterior", "sample_stats", "observed_data", "constant_data"):
        assert group in idata.groups()
    report = diagnostics(idata)
    assert {"rhat_max", "ess_bulk_min", "divergences"} <= set(report)
    assert report["chains"] == 2
    assert not any(str(v).endswith("__") for v in idata.posterior.data_vars)
    # the checks cover the model's quantities, not the sampler's coordinates
    checked = set(model_quantities(idata.posterior))
    assert {"theta_dir", "base_dir", "kappa0_dir", "conc_dir", "traj_task_coef"} <= checked
    # the posterior holds the model's quantities; the sampler's coordinates are apart
    assert checked == set(idata.posterior.data_vars)
    coordinates = set(idata[SAMPLER_GROUP].data_vars)
    assert {"theta_dir_raw", "theta_dir_raw_exp", "base_dir_raw", "traj_trial_raw"} <= coordinates
    assert not coordinates & checked
    assert lib.last_diagnostics is not None
    assert lib.last_diagnostics["ess_bulk_var"] in checked
    assert lib.diagnostics()["rhat_var"] in checked


@pytest.mark.slow
def test_fit_warns_on_failed_checks_and_reuses_the_compiled_kernel(recovery_fits) -> None:
    """Too few draws: a ConvergenceWarning; other data: no new compilation."""
    data, _ = simulate_tasks(seed=5, n_time=40)
    sampler = recovery_fits[0][0].sampler_config["sampler"]
    lib = TaskLibrary(
        sampler_config={"sampler": sampler, "draws": 30, "tune": 30, "chains": 2}, name="short"
    )
    with pytest.warns(ConvergenceWarning, match="bulk ESS"):
        lib.fit(data, random_seed=0)
    assert lib.last_diagnostics is not None and lib.last_diagnostics["ess_bulk_min"] < 400
    timings = lib.last_timings or {}
    assert {"compile_s", "sample_s", "peak_rss_mib"} <= set(timings)
    if sampler == "nutpie":
        # the kernel compiled for the recovery fits serves other tasks, trials and
        # sizes: what is left is packing the data (milliseconds)
        assert timings["compile_s"] < 1.0
    # the posterior carries this fit's labels, not those of the compiled model's data
    assert lib.posterior["trial"].values.tolist() == lib.packed.coords["trial"]


@pytest.mark.slow
def test_posterior_predictive(recovery_fits) -> None:
    lib, _ = recovery_fits[0]
    pp = lib.sample_posterior_predictive(random_seed=1, extend=False)
    counts = pp.posterior_predictive["counts_dir"]
    totals = counts.sum("direction").isel(chain=0, draw=0).values
    np.testing.assert_array_equal(totals, lib.packed.totals("dir"))
    assert pp.posterior_predictive["position"].shape[-1] == 3
    # replicated counts come from the posterior's theta, not from draws of the prior
    # (PyMC draws anew what depends on data it cannot match in constant_data)
    n = lib.packed.totals("dir")  # (trial, phase)
    share = counts.sum(("chain", "draw")) / (
        n[..., None] * counts.sizes["draw"] * counts.sizes["chain"]
    )
    tot = lib.packed.task_of_trial
    theta = lib.posterior["theta_dir"].mean(("chain", "draw")).values  # (task, phase, dir)
    for g in range(theta.shape[0]):
        rows = (tot == g)[:, None] & (n > 0)  # (trial, phase)
        for i in range(theta.shape[1]):
            sel = rows[:, i]
            if sel.any():
                got = share.values[sel, i].mean(0)
                np.testing.assert_allclose(got, theta[g, i], atol=0.03)


@pytest.mark.slow
def test_prior_predictive_and_numpy_deterministics() -> None:
    """Prior draws are proper, and the NumPy deterministics equal the model's."""
    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=10)
    lib = TaskLibrary(model_config={"trial_parameterization": "noncentered"})
    prior = lib.sample_prior_predictive(data, draws=20, random_seed=0)
    theta = prior.prior["theta_dir"]
    np.testing.assert_allclose(theta.sum("direction").values, 1.0)
    assert float(theta.min()) >= 0.0
    free = [v.name for v in lib.build_model(data).free_RVs]
    again = lib._derive(prior.prior[free], lib._pack(data))
    assert not any(is_sampler_coordinate(v) for v in again.data_vars)
    names = ("theta_dir", "theta_ori", "base_dir", "conc_dir", "conc_ori", "traj_task_coef")
    for name in names:
        np.testing.assert_allclose(again[name].values, prior.prior[name].values, rtol=1e-9)
    for name in ("traj_trial_coef", "traj_noise_sd", "traj_segment_coef"):
        np.testing.assert_allclose(
            again[name].values, prior.prior[name].values, rtol=1e-9, atol=1e-12
        )


@pytest.mark.slow
def test_numpy_deterministics_with_fixed_shared_hyperparameters(rng) -> None:
    """The model of add_task: theta and conc from the fixed base, kappa0 and conc_mu."""
    import pymc as pm

    data, _ = simulate_tasks(seed=2, n_tasks=1, n_trials=3, n_time=10)
    lib = TaskLibrary()
    packed = lib._pack(data)
    n_phase = len(packed.coords["phase"])
    fixed = {}
    for kind, n_feat in (("dir", 9), ("ori", 3)):
        fixed[f"base_{kind}"] = rng.dirichlet(np.ones(n_feat), size=n_phase)
        fixed[f"kappa0_{kind}"] = np.asarray(13.0)
        fixed[f"conc_mu_{kind}"] = np.asarray(1.7)
    model = lib._build(packed, fixed, predictive=True)
    with model:
        prior = pm.sample_prior_predictive(
            draws=20, random_seed=1, compile_kwargs={"mode": "FAST_COMPILE"}
        ).prior
    free = [v.name for v in model.free_RVs]
    assert not {"base_dir_raw", "kappa0_dir", "conc_mu_dir"} & set(free)
    again = lib._derive(prior[free], packed, fixed)
    for name in ("theta_dir", "theta_ori", "conc_dir", "conc_ori"):
        np.testing.assert_allclose(again[name].values, prior[name].values, rtol=1e-9)


def _without_a_phase() -> dict[str, xr.Dataset]:
    data, _ = simulate_tasks(seed=0, n_trials=3, n_time=12)
    d1 = data["task1"].copy(deep=True)
    d1["counts_dir"][:, 2] = 0
    d1["counts_ori"][:, 2] = 0
    return {"task0": data["task0"], "task1": d1}


@pytest.mark.slow
@pytest.mark.parametrize(
    "config",
    [{}, {"likelihood": "student_t", "trial_parameterization": "noncentered"}],
    ids=["normal", "student_t"],
)
def test_sampled_model_has_the_generative_log_density(config) -> None:
    """Sufficient statistics and the written-out likelihood change nothing.

    The sampler's model (trajectory likelihood from per-trial sufficient
    statistics, Dirichlet-multinomial written out) and the generative model of
    :meth:`TaskLibrary.build_model` have the same log density at any point, also
    with a task that lacks a phase (its rows contribute zero).
    """
    lib = TaskLibrary(model_config=config)
    packed = lib._pack(_without_a_phase())
    sampled = lib._build(packed, None)
    generative = lib._build(packed, None, predictive=True)
    assert {v.name for v in sampled.free_RVs} == {v.name for v in generative.free_RVs}
    # Python linker: the graphs' values are compared, and C would compile for a minute
    f_s = sampled.compile_logp(mode="FAST_COMPILE")
    f_g = generative.compile_logp(mode="FAST_COMPILE")
    rng = np.random.default_rng(1)
    start = sampled.initial_point()
    for _ in range(3):
        point = {k: v + rng.normal(0.0, 0.5, size=np.shape(v)) for k, v in start.items()}
        np.testing.assert_allclose(f_s(point), f_g(point), rtol=1e-10)


@pytest.mark.slow
def test_relevance_table_and_plot(recovery_fits) -> None:
    lib, truth = recovery_fits[0]
    table = feature_relevance(lib.idata)
    assert list(table.columns) == [
        "task",
        "phase",
        "kind",
        "feature",
        "p_occurrence_mean",
        "hdi_low",
        "hdi_high",
        "prob_relevant",
        "relevant",
    ]
    assert set(table["kind"]) == {"dir", "ori"}
    assert table["hdi_low"].between(0.0, 1.0).all() and table["hdi_high"].between(0.0, 1.0).all()
    assert table["hdi_low"].le(table["hdi_high"]).all()
    # the mean of a posterior piled against 0 or 1 can lie outside its 94 % HDI
    inside = table["p_occurrence_mean"].between(table["hdi_low"], table["hdi_high"])
    assert inside.mean() >= 0.9, table.loc[~inside]
    ds = relevance_dataset(lib.idata)
    assert isinstance(ds, xr.Dataset) and "relevant_dir" in ds
    # a dominant feature is relevant, a rare one is not
    theta = truth["theta_dir"]
    top = table[(table.kind == "dir")].merge(
        theta.to_dataframe(name="true").reset_index().rename(columns={"direction": "feature"})
    )
    assert top.loc[top.true > 0.5, "relevant"].all()
    assert not top.loc[top.true < 0.005, "relevant"].any()
    fig = plot_relevance(lib.idata, kind="ori", task="task0")
    assert fig.axes


@pytest.mark.slow
def test_add_task_keeps_others(recovery_fits, tmp_path) -> None:
    lib, _ = recovery_fits[1]
    data, _ = simulate_tasks(seed=11, n_tasks=1, n_trials=6, n_time=40)
    # sampled by nutpie on the one Numba kernel, which serves fixed hyperparameters too
    before = lib.posterior["theta_dir"].values.copy()
    shared = lib.shared_posterior_means()
    new = lib.add_task("newtask", data["task0"], random_seed=3)
    assert "base_dir" not in new.posterior
    assert lib.tasks == ["task0", "task1", "newtask"]
    after = lib.posterior["theta_dir"]
    np.testing.assert_array_equal(after.isel(task=slice(0, 2)).values, before)
    np.testing.assert_array_equal(
        after.sel(task="newtask").values, new.posterior["theta_dir"].sel(task="newtask").values
    )
    np.testing.assert_allclose(lib.shared_posterior_means()["base_dir"], shared["base_dir"])
    assert lib.packed.n_trials == 26
    # read back, the added task's posterior is derived with its own fixed values
    back = load(lib.save(tmp_path / "added.nc"))
    assert set(back.posterior.data_vars) == set(lib.posterior.data_vars)
    for var in lib.posterior.data_vars:
        np.testing.assert_array_equal(back.posterior[var].values, lib.posterior[var].values)
    pp = lib.sample_posterior_predictive(random_seed=0, var_names=["counts_dir"], extend=False)
    assert pp.posterior_predictive.sizes["trial"] == 26
    with pytest.raises(InputError, match="already"):
        lib.add_task("newtask", data["task0"])
