"""The settings of the hierarchical model and of its sampler, with their defaults.

``model_config`` (priors, basis, likelihood, parameterisation rules) and
``sampler_config`` (NUTS settings and convergence checks) of
:class:`~motionpatterns.model.TaskLibrary`, as pymc-marketing's ModelBuilder
keeps them: plain dicts of defaults, overridden key by key, unknown keys
refused.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import Any

from motionpatterns.errors import InputError
from motionpatterns.model.data import COUNT_KINDS

DEFAULT_MODEL_CONFIG: dict[str, Any] = {
    "segments_per_phase": 1,
    "continuity": "C1",
    "likelihood": "normal",
    "student_t_nu": 4.0,
    "trial_parameterization": "auto",
    "theta_parameterization": "auto",
    "base_alpha": 1.0,
    "kappa0_log_mu": math.log(20.0),
    "kappa0_log_sd": 0.5,
    "conc_log_mu": math.log(10.0),
    "conc_log_mu_sd": 1.0,
    "conc_log_sd": 0.75,
    "coef_prior_sd": 2.0,
    "trial_sd_prior": 0.5,
    "noise_sd_prior": 0.5,
}

"""Default model configuration; see :mod:`motionpatterns.model.builder` for each prior.

``theta_parameterization`` is ``"auto"``
(:func:`~motionpatterns.model.parameterisation.theta_noncentered`), ``"noncentered"`` or
``"centered"`` (every entry in one form, for comparison).
``kappa0_log_sd`` is 0.5 (1.0 before): ``kappa0`` from 7 to 54 within two standard deviations of 20,
still wide for tasks that share little or much with the base. With one or two
tasks ``kappa0`` is informed mostly by its prior (it has the lowest ESS of the
model), and the narrower prior is a smaller range for the sampler to cross.
"""

#: the allowed values of the model settings that are names
MODEL_CHOICES: dict[str, tuple[str, ...]] = {
    "continuity": ("C1", "C0"),
    "likelihood": ("normal", "student_t"),
    "trial_parameterization": ("auto", "centered", "noncentered"),
    "theta_parameterization": ("auto", "noncentered", "centered"),
}

#: posterior attribute holding the sampler's convergence summary (JSON; NUTS fits only)
DIAGNOSTICS_ATTR = "mp_diagnostics"

DEFAULT_SAMPLER_CONFIG: dict[str, Any] = {
    "sampler": "nutpie",
    "draws": 2500,
    "thin": 2,
    "tune": 500,
    "chains": 2,
    "cores": None,
    "target_accept": 0.9,
    "progressbar": False,
    "check_convergence": True,
    "rhat_max": 1.01,
    "ess_min": 400.0,
}
"""Default sampler configuration; ``sampler`` is ``"nutpie"`` or ``"pymc"``.

500 tuning steps: nutpie's adaptation has settled by then (1500 on pick-and-lift
trials gave no higher ESS; 1000 on the demo's three tasks left r-hat at 1.009-1.012).
2 chains of 2500 draws: on the demo's fit (three tasks, 54 trials) the slowest
quantity, ``base_dir`` (the shared base, informed by three tasks' ``theta``), reached
r-hat 1.005 and a bulk ESS of at least 575 with seeds 0 and 1, where 1500 draws left
r-hat at 1.012-1.015 and 1000 draws, on pick-and-lift trials alone, 1.017. The extra
draws cost about half the sampling time (36 s to 54 s on the demo's fit, 2 cores).

``thin``: every second draw is kept. The slowest quantity's draws are correlated over
several steps, so the half kept holds most of its information: on 7 pick-and-lift
trials, ``base_dir``'s bulk ESS is 686 from 1250 kept draws per chain against 734 from
all 2500 (r-hat 1.0055 against 1.0044), while the model file halves (14.7 MB to about
8 MB) and recognition reads at most 200 draws anyway. Convergence is reported on the
kept draws; divergences are counted over all of them.
"""

#: ``theta_parameterization="auto"`` centres the entries expected to have at least this shape
CENTRED_MIN_SHAPE = 0.5

#: the shared hyperparameters of each count part, fixed by :meth:`TaskLibrary.add_task`
SHARED_VARS: tuple[str, ...] = tuple(
    f"{v}_{k}" for k in COUNT_KINDS for v in ("base", "kappa0", "conc_mu")
)

#: posterior draws under which :attr:`TaskLibrary.idata` replicates the data
PREDICTIVE_DRAWS = 500
#: draws of the prior and prior predictive in :attr:`TaskLibrary.idata`: PyMC draws them one
#: at a time on PyTensor's Python linker, about 50 ms each with 21 trials (C would compile for
#: a minute on a fresh machine); enough for a prior predictive check
PRIOR_DRAWS = 100


def merge_config(
    defaults: dict[str, Any], user: Mapping[str, Any] | None, what: str
) -> dict[str, Any]:
    """``defaults`` updated with ``user``; a key ``defaults`` lacks is refused, naming it."""
    merged = copy.deepcopy(defaults)
    for key, value in (user or {}).items():
        if key not in defaults:
            raise InputError(f"unknown {what} key; known: {sorted(defaults)}", field=str(key))
        merged[key] = value
    return merged
