"""The sampler's log density and its gradient, written out in Numba.

This is the log density of the model :meth:`TaskLibrary._build` writes for the
sampler (the same free variables, transforms and constants as PyMC's
``model.compile_logp()``, tested to 1e-9), with the gradient derived by hand.
It exists because PyTensor's Numba backend turns that graph into some 600 small
functions: about 140 s of compiling for the first fit of every new model
structure (and a new number of trials was a new structure). This kernel does
not depend on the sizes of the model: Numba compiles it once per machine (about
10 s), caches it on disk, and every later process loads it in a fraction of a
second, whatever the tasks, phases, classes, trials or samples.

Layout
------
The data of one fit are two flat arrays, ``ints`` (``int64``) and ``floats``
(``float64``), built by :func:`pack`. ``ints`` starts with a header per part
(direction counts, orientation counts, trajectory): sizes, where each free
block starts in the point ``x``, and where each data array starts in ``ints``
or ``floats`` (the ``K_*`` and ``T_*`` constants). A part that is absent has a
zero ``*_PRESENT`` field. nutpie calls :func:`_logp_cfunc` and
:func:`_expand_cfunc` with a table of the two arrays' addresses and lengths.

Free variables, in the order of the point
-----------------------------------------
Per count kind ``k`` present (``dir``, then ``ori``): ``base_k_raw`` (phase,
feature; unless fixed), ``kappa0_k_log__`` (unless fixed), ``conc_mu_k``
(unless fixed), ``theta_k_raw`` and ``theta_k_raw_exp`` (task, phase, feature),
``conc_k_raw`` (task, phase). Then the trajectory: ``traj_task_z`` (task,
axis, basis), ``traj_trial_sd_z_log__`` and ``traj_noise_sd_z_log__`` (task,
axis), ``traj_trial_raw`` (trial, axis, basis). The draws nutpie stores are the
same blocks with the log-transformed ones exponentiated (``kappa0_k``,
``traj_trial_sd_z``, ``traj_noise_sd_z``).
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import math
from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from nutpie.compile_pymc import CompiledPyMCModel

from motionpatterns import dims
from motionpatterns.model.data import BASIS, COUNT_KINDS

__all__ = ["DensityModel", "digamma", "pack", "sampler_model"]

_LOG_2PI = math.log(2.0 * math.pi)
_HALF_LOG_2_OVER_PI = 0.5 * math.log(2.0 / math.pi)


def _digamma_py(x: float) -> float:
    """Digamma of a real number: reflection, recurrence to x >= 10, asymptotic series.

    The series is summed to the x^-14 term, whose neighbour is below 1e-16 of
    the value at x = 10.
    """
    x = float(x)
    if math.isnan(x):
        return math.nan
    result = 0.0
    if x <= 0.0:
        if x == math.floor(x):
            return -math.inf if x == 0.0 else math.nan
        result = -math.pi / math.tan(math.pi * x)
        x = 1.0 - x
    while x < 10.0:
        result -= 1.0 / x
        x += 1.0
    f = 1.0 / (x * x)
    series = f * (
        -1.0 / 12.0
        + f
        * (
            1.0 / 120.0
            + f
            * (
                -1.0 / 252.0
                + f * (1.0 / 240.0 + f * (-1.0 / 132.0 + f * (691.0 / 32760.0 + f * (-1.0 / 12.0))))
            )
        )
    )
    return result + math.log(x) - 0.5 / x + series


#: the kernel's compile options: IEEE division (inf, nan) instead of Python's exceptions,
#: which a C callback cannot raise; the callback reports a non-finite density instead
_jit = numba.njit(cache=True, error_model="numpy")

digamma = _jit(_digamma_py)
"""Numba digamma (matches ``scipy.special.psi`` to about 1e-15 relative)."""

# -- header of a count part (offsets into ints: I_, floats: F_, the point: X_) -------------
K_PRESENT, K_G, K_P, K_F, K_R, K_NNZ = 0, 1, 2, 3, 4, 5
K_BASE_FREE, K_KAPPA_FREE, K_CMU_FREE = 6, 7, 8
K_X_BASE, K_X_KAPPA, K_X_CMU, K_X_RAW, K_X_EXP, K_X_CONC = 9, 10, 11, 12, 13, 14
K_I_TOT, K_I_NZ = 15, 16
K_F_N, K_F_CNT, K_F_NC, K_F_BASE, K_F_PAR, K_F_CNC = 17, 18, 19, 20, 21, 22
K_SIZE = 23
#: the count part's scalars in floats[K_F_PAR:], in this order
K_PARAMS = (
    "base_alpha",
    "kappa0_log_mu",
    "kappa0_log_sd",
    "conc_log_mu",
    "conc_log_mu_sd",
    "conc_log_sd",
    "loglik_const",
    "kappa0_fixed",
    "conc_mu_fixed",
)

# -- header of the trajectory part ----------------------------------------------------------
T_PRESENT, T_G, T_A, T_B, T_R, T_OBS, T_STUDENT = 0, 1, 2, 3, 4, 5, 6
T_X_Z, T_X_SDT, T_X_SDN, T_X_RAW = 7, 8, 9, 10
T_I_TOT, T_I_TRO = 11, 12
T_F_NC, T_F_R, T_F_ZLS, T_F_RSS, T_F_NOBS, T_F_DESIGN, T_F_Y, T_F_PAR = (
    13,
    14,
    15,
    16,
    17,
    18,
    19,
    20,
)
T_SIZE = 21
#: the trajectory part's scalars in floats[T_F_PAR:], in this order
T_PARAMS = ("coef_prior_sd", "trial_sd_prior", "noise_sd_prior", "loglik_const", "student_t_nu")

#: ints[0:3]: n_dim, n_expanded and where the table of log-transformed spans starts;
#: then each part's header
H_EXPAND = 2
H_DIR, H_ORI, H_TRAJ = 3, 3 + K_SIZE, 3 + 2 * K_SIZE
H_END = H_TRAJ + T_SIZE


# -- Dirichlet as normalised Gamma variables (see distributions.log_gamma_from_raw) --------------
@_jit
def _loc_scale(b: float) -> tuple[float, float, float, float]:
    """``loc(b)``, ``scale(b)`` of builder._log_gamma_loc_scale and their derivatives."""
    loc = math.log(b + 0.5) - 1.0 / b
    s2 = 1.0 / (b * b) + 1.0 / (b + 0.5)
    scale = math.sqrt(s2)
    dloc = 1.0 / (b + 0.5) + 1.0 / (b * b)
    ds2 = -2.0 / (b * b * b) - 1.0 / ((b + 0.5) * (b + 0.5))
    return loc, scale, dloc, 0.5 * ds2 / scale


# a numba kernel whose gradient is written out alongside: kept in one piece (C901)
@_jit
def _count_part(x: np.ndarray, grad: np.ndarray, ints: np.ndarray, floats: np.ndarray, h: int):  # noqa: C901
    """Log density of one count kind; adds its gradient into ``grad``."""
    if ints[h + K_PRESENT] == 0:
        return 0.0
    n_g, n_p, n_f, n_r, nnz = (
        ints[h + K_G],
        ints[h + K_P],
        ints[h + K_F],
        ints[h + K_R],
        ints[h + K_NNZ],
    )
    par = floats[ints[h + K_F_PAR] :]
    base_alpha, k_mu, k_sd, cm_mu, cm_sd, c_sd, const = (
        par[0],
        par[1],
        par[2],
        par[3],
        par[4],
        par[5],
        par[6],
    )
    tot = ints[ints[h + K_I_TOT] : ints[h + K_I_TOT] + n_r]
    nz = ints[ints[h + K_I_NZ] : ints[h + K_I_NZ] + 3 * nnz]
    n_steps = floats[ints[h + K_F_N] : ints[h + K_F_N] + n_r * n_p]
    cnt = floats[ints[h + K_F_CNT] : ints[h + K_F_CNT] + nnz]
    ncm = floats[ints[h + K_F_NC] : ints[h + K_F_NC] + n_g * n_p * n_f]
    lp = const

    # base[p, :] = softmax(base_raw[p, :]), base_raw ~ log Gamma(base_alpha)
    base = np.empty(n_p * n_f)
    base_free = ints[h + K_BASE_FREE] != 0
    xb = ints[h + K_X_BASE]
    if base_free:
        lg_alpha = math.lgamma(base_alpha)
        for p in range(n_p):
            vmax = -np.inf
            for f in range(n_f):
                v = x[xb + p * n_f + f]
                lp += base_alpha * v - math.exp(v) - lg_alpha
                vmax = max(vmax, v)
            total = 0.0
            for f in range(n_f):
                e = math.exp(x[xb + p * n_f + f] - vmax)
                base[p * n_f + f] = e
                total += e
            for f in range(n_f):
                base[p * n_f + f] /= total
    else:
        fb = ints[h + K_F_BASE]
        for i in range(n_p * n_f):
            base[i] = floats[fb + i]

    # kappa0 ~ LogNormal, sampled as its log
    kappa_free = ints[h + K_KAPPA_FREE] != 0
    xk = ints[h + K_X_KAPPA]
    if kappa_free:
        lk = x[xk]
        kappa = math.exp(lk)
        zk = (lk - k_mu) / k_sd
        lp += -0.5 * zk * zk - math.log(k_sd) - 0.5 * _LOG_2PI
    else:
        kappa = par[7]
        lk = math.log(kappa)
    cmu_free = ints[h + K_CMU_FREE] != 0
    xcm = ints[h + K_X_CMU]
    if cmu_free:
        cm = x[xcm]
        zc = (cm - cm_mu) / cm_sd
        lp += -0.5 * zc * zc - math.log(cm_sd) - 0.5 * _LOG_2PI
    else:
        cm = par[8]

    # theta[g, p, :] = softmax(log g), log g from the raw variables
    xr, xe = ints[h + K_X_RAW], ints[h + K_X_EXP]
    size = n_g * n_p * n_f
    theta = np.empty(size)
    dx_dr = np.empty(size)
    dx_de = np.empty(size)
    dx_da = np.empty(size)
    centred = np.empty(size)
    ga = np.zeros(n_p * n_f)  # d lp / d a[p, f], a = kappa0 * base
    glk = 0.0  # d lp / d log kappa0 through the centred entries' shift
    logx = np.empty(n_f)
    for g in range(n_g):
        for p in range(n_p):
            vmax = -np.inf
            for f in range(n_f):
                i = (g * n_p + p) * n_f + f
                a = kappa * base[p * n_f + f]
                r = x[xr + i]
                ee = math.exp(x[xe + i])
                lp += x[xe + i] - ee
                grad[xe + i] += 1.0 - ee
                centred[i] = 0.0
                if ncm[i] > 0.5:
                    b = a + 1.0
                    loc, scale, dloc, dscale = _loc_scale(b)
                    v = loc + scale * r
                    ev = math.exp(v)
                    lp += b * v - ev - math.lgamma(b) + math.log(scale)
                    grad[xr + i] += scale * (b - ev)
                    ga[p * n_f + f] += (
                        v + (b - ev) * (dloc + dscale * r) - digamma(b) + dscale / scale
                    )
                    xv = v - ee / a
                    dx_dr[i] = scale
                    dx_de[i] = -ee / a
                    dx_da[i] = dloc + dscale * r + ee / (a * a)
                else:
                    # log g = raw + log kappa0 (see distributions.dirichlet_rv)
                    xv = r + lk
                    d_v = a - math.exp(xv)
                    lp += a * xv - math.exp(xv) - math.lgamma(a)
                    grad[xr + i] += d_v
                    glk += d_v
                    ga[p * n_f + f] += xv - digamma(a)
                    centred[i] = 1.0
                    dx_dr[i] = 1.0
                    dx_de[i] = 0.0
                    dx_da[i] = 0.0
                logx[f] = xv
                vmax = max(vmax, xv)
            total = 0.0
            for f in range(n_f):
                e = math.exp(logx[f] - vmax)
                theta[(g * n_p + p) * n_f + f] = e
                total += e
            for f in range(n_f):
                theta[(g * n_p + p) * n_f + f] /= total

    # log conc[g, p] ~ Normal(conc_mu, conc_log_sd): centred (raw = log conc) or
    # non-centred (log conc = conc_mu + conc_log_sd * raw) per entry
    xc = ints[h + K_X_CONC]
    cnc = floats[ints[h + K_F_CNC] : ints[h + K_F_CNC] + n_g * n_p]
    conc = np.empty(n_g * n_p)
    dlc_dz = np.empty(n_g * n_p)
    gc = np.zeros(n_g * n_p)  # d lp / d conc
    gcm = 0.0
    for j in range(n_g * n_p):
        z = x[xc + j]
        if cnc[j] > 0.5:
            conc[j] = math.exp(cm + c_sd * z)
            lp += -0.5 * z * z - 0.5 * _LOG_2PI
            grad[xc + j] -= z
            dlc_dz[j] = c_sd
        else:
            conc[j] = math.exp(z)
            zc = (z - cm) / c_sd
            lp += -0.5 * zc * zc - math.log(c_sd) - 0.5 * _LOG_2PI
            grad[xc + j] -= zc / c_sd
            gcm += zc / c_sd
            dlc_dz[j] = 1.0

    # Dirichlet-multinomial: rows with steps, then the nonzero counts
    for r in range(n_r):
        g = tot[r]
        for p in range(n_p):
            n = n_steps[r * n_p + p]
            if n > 0.0:
                c = conc[g * n_p + p]
                lp += math.lgamma(c) - math.lgamma(n + c)
                gc[g * n_p + p] += digamma(c) - digamma(n + c)
    gth = np.zeros(size)  # d lp / d theta
    for k in range(nnz):
        r, p, f = nz[3 * k], nz[3 * k + 1], nz[3 * k + 2]
        g = tot[r]
        j = g * n_p + p
        i = j * n_f + f
        alpha = conc[j] * theta[i]
        lp += math.lgamma(cnt[k] + alpha) - math.lgamma(alpha)
        w = digamma(cnt[k] + alpha) - digamma(alpha)
        gc[j] += theta[i] * w
        gth[i] += conc[j] * w

    for j in range(n_g * n_p):
        grad[xc + j] += dlc_dz[j] * conc[j] * gc[j]
        if cnc[j] > 0.5:
            gcm += conc[j] * gc[j]
    # back through the softmax to log g, then to the raw variables and a
    for j in range(n_g * n_p):
        dot = 0.0
        for f in range(n_f):
            dot += theta[j * n_f + f] * gth[j * n_f + f]
        for f in range(n_f):
            i = j * n_f + f
            gx = theta[i] * (gth[i] - dot)
            grad[xr + i] += gx * dx_dr[i]
            grad[xe + i] += gx * dx_de[i]
            ga[(j % n_p) * n_f + f] += gx * dx_da[i]
            glk += gx * centred[i]
    if kappa_free:
        gk = 0.0
        for i in range(n_p * n_f):
            gk += ga[i] * base[i]
        grad[xk] += kappa * gk + glk - (lk - k_mu) / (k_sd * k_sd)
    if base_free:
        for p in range(n_p):
            dot = 0.0
            for f in range(n_f):
                dot += base[p * n_f + f] * ga[p * n_f + f] * kappa
            for f in range(n_f):
                i = p * n_f + f
                grad[xb + i] += base[i] * (ga[i] * kappa - dot) + base_alpha - math.exp(x[xb + i])
    if cmu_free:
        grad[xcm] += gcm - (cm - cm_mu) / (cm_sd * cm_sd)
    return lp


# a numba kernel whose gradient is written out alongside: kept in one piece (C901)
@_jit
def _trajectory_part(x: np.ndarray, grad: np.ndarray, ints: np.ndarray, floats: np.ndarray):  # noqa: C901
    """Log density of the trajectory part; adds its gradient into ``grad``."""
    h = H_TRAJ
    if ints[h + T_PRESENT] == 0:
        return 0.0
    n_g, n_a, n_b, n_r, n_obs = (
        ints[h + T_G],
        ints[h + T_A],
        ints[h + T_B],
        ints[h + T_R],
        ints[h + T_OBS],
    )
    par = floats[ints[h + T_F_PAR] :]
    coef_sd, trial_sd, noise_sd, const, nu = par[0], par[1], par[2], par[3], par[4]
    xz, xst, xsn, xraw = ints[h + T_X_Z], ints[h + T_X_SDT], ints[h + T_X_SDN], ints[h + T_X_RAW]
    tot = ints[ints[h + T_I_TOT] : ints[h + T_I_TOT] + n_r]
    ncm = floats[ints[h + T_F_NC] : ints[h + T_F_NC] + n_g * n_a]
    lp = const

    for i in range(n_g * n_a * n_b):
        z = x[xz + i]
        lp += -0.5 * (z / coef_sd) ** 2 - math.log(coef_sd) - 0.5 * _LOG_2PI
        grad[xz + i] -= z / (coef_sd * coef_sd)
    sdt = np.empty(n_g * n_a)
    sdn = np.empty(n_g * n_a)
    g_sdt = np.zeros(n_g * n_a)
    g_sdn = np.zeros(n_g * n_a)
    for j in range(n_g * n_a):
        sdt[j] = math.exp(x[xst + j])
        sdn[j] = math.exp(x[xsn + j])
        # HalfNormal with the log transform's Jacobian
        lp += _HALF_LOG_2_OVER_PI - math.log(trial_sd) - 0.5 * (sdt[j] / trial_sd) ** 2
        lp += x[xst + j]
        lp += _HALF_LOG_2_OVER_PI - math.log(noise_sd) - 0.5 * (sdn[j] / noise_sd) ** 2
        lp += x[xsn + j]
        grad[xst + j] += 1.0 - (sdt[j] / trial_sd) ** 2
        grad[xsn + j] += 1.0 - (sdn[j] / noise_sd) ** 2

    # trial coefficients: centred (nc 0) or non-centred (nc 1) per task and axis
    zt = np.empty(n_r * n_a * n_b)
    for r in range(n_r):
        g = tot[r]
        for a in range(n_a):
            j = g * n_a + a
            nc = ncm[j]
            sd_r = sdt[j]
            sig = nc + (1.0 - nc) * sd_r
            for b in range(n_b):
                i = (r * n_a + a) * n_b + b
                zg = x[xz + j * n_b + b]
                raw = x[xraw + i]
                d = raw - (1.0 - nc) * zg
                lp += -0.5 * (d / sig) ** 2 - math.log(sig) - 0.5 * _LOG_2PI
                grad[xraw + i] -= d / (sig * sig)
                grad[xz + j * n_b + b] += (1.0 - nc) * d / (sig * sig)
                g_sdt[j] += (1.0 - nc) * (d * d / (sig * sig * sig) - 1.0 / sig)
                zt[i] = nc * zg + (nc * sd_r + 1.0 - nc) * raw

    gzt = np.zeros(n_r * n_a * n_b)
    if ints[h + T_STUDENT] == 0:
        # normal likelihood from each trial's sufficient statistics
        rf = floats[ints[h + T_F_R] :]
        zls = floats[ints[h + T_F_ZLS] :]
        rss = floats[ints[h + T_F_RSS] :]
        nobs = floats[ints[h + T_F_NOBS] :]
        d = np.empty(n_b)
        q = np.empty(n_b)
        for r in range(n_r):
            g = tot[r]
            for a in range(n_a):
                j = g * n_a + a
                i0 = (r * n_a + a) * n_b
                for b in range(n_b):
                    d[b] = zt[i0 + b] - zls[i0 + b]
                ss = rss[r * n_a + a]
                for k in range(n_b):
                    acc = 0.0
                    for b in range(n_b):
                        acc += rf[(r * n_b + k) * n_b + b] * d[b]
                    q[k] = acc
                    ss += acc * acc
                s = sdn[j]
                lp += -0.5 * ss / (s * s) - nobs[r] * math.log(s)
                g_sdn[j] += ss / (s * s * s) - nobs[r] / s
                for b in range(n_b):
                    acc = 0.0
                    for k in range(n_b):
                        acc += rf[(r * n_b + k) * n_b + b] * q[k]
                    gzt[i0 + b] -= acc / (s * s)
    else:
        tro = ints[ints[h + T_I_TRO] : ints[h + T_I_TRO] + n_obs]
        design = floats[ints[h + T_F_DESIGN] :]
        y = floats[ints[h + T_F_Y] :]
        c_t = math.lgamma(0.5 * (nu + 1.0)) - math.lgamma(0.5 * nu) - 0.5 * math.log(nu * math.pi)
        for o in range(n_obs):
            r = tro[o]
            g = tot[r]
            for a in range(n_a):
                j = g * n_a + a
                i0 = (r * n_a + a) * n_b
                mu = 0.0
                for b in range(n_b):
                    mu += design[o * n_b + b] * zt[i0 + b]
                s = sdn[j]
                e = y[o * n_a + a] - mu
                den = nu * s * s + e * e
                lp += c_t - math.log(s) - 0.5 * (nu + 1.0) * math.log1p(e * e / (nu * s * s))
                gmu = (nu + 1.0) * e / den
                g_sdn[j] += -1.0 / s + (nu + 1.0) * e * e / (s * den)
                for b in range(n_b):
                    gzt[i0 + b] += gmu * design[o * n_b + b]

    # back from the trial coefficients to the sampler's variables
    for r in range(n_r):
        g = tot[r]
        for a in range(n_a):
            j = g * n_a + a
            nc = ncm[j]
            for b in range(n_b):
                i = (r * n_a + a) * n_b + b
                grad[xz + j * n_b + b] += nc * gzt[i]
                grad[xraw + i] += (nc * sdt[j] + 1.0 - nc) * gzt[i]
                g_sdt[j] += nc * gzt[i] * x[xraw + i]
    for j in range(n_g * n_a):
        grad[xst + j] += sdt[j] * g_sdt[j]
        grad[xsn + j] += sdn[j] * g_sdn[j]
    return lp


@_jit
def logp_grad(x: np.ndarray, ints: np.ndarray, floats: np.ndarray) -> tuple[float, np.ndarray]:
    """Log density and its gradient at the unconstrained point ``x``."""
    grad = np.zeros(x.size)
    lp = 0.0
    for h in (H_DIR, H_ORI):  # one compiled specialisation for both count kinds
        lp += _count_part(x, grad, ints, floats, h)
    lp += _trajectory_part(x, grad, ints, floats)
    return lp, grad


@_jit
def expand(x: np.ndarray, ints: np.ndarray, out: np.ndarray) -> None:
    """The draw nutpie stores: ``x`` with the log-transformed blocks exponentiated."""
    for i in range(x.size):
        out[i] = x[i]
    start = ints[H_EXPAND]
    n_blocks = ints[start]
    for k in range(n_blocks):
        lo, hi = ints[start + 1 + 2 * k], ints[start + 2 + 2 * k]
        for i in range(lo, hi):
            out[i] = math.exp(x[i])


_PTR = numba.types.CPointer(numba.types.double)


@_jit
def _unpack(user_data: Any) -> tuple[np.ndarray, np.ndarray]:
    table = numba.carray(user_data, (4,), np.int64)
    ints = numba.carray(_as_pointer(table[0]), (table[1],), np.int64)
    floats = numba.carray(_as_pointer(table[2]), (table[3],), np.float64)
    return ints, floats


@numba.extending.intrinsic
def _as_pointer(typingctx: Any, address: Any) -> Any:
    """A void pointer from an integer address (``numba.carray`` gives it a dtype)."""
    from numba.core import cgutils, types

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(address), codegen


def _logp_cfunc(dim: int, x_: Any, out_: Any, logp_: Any, user_data_: Any) -> int:
    ints, floats = _unpack(user_data_)
    if dim != ints[0]:
        return -1
    x = numba.carray(x_, (dim,))
    out = numba.carray(out_, (dim,))
    logp = numba.carray(logp_, (1,))
    value, grad = logp_grad(x, ints, floats)
    logp[0] = value
    for i in range(dim):
        out[i] = grad[i]
        if not math.isfinite(grad[i]):
            return 3
    if not math.isfinite(value):
        return 4
    return 0


def _expand_cfunc(dim: int, expanded: int, x_: Any, out_: Any, user_data_: Any) -> int:
    ints, _ = _unpack(user_data_)
    if dim != ints[0] or expanded != ints[1]:
        return -1
    x = numba.carray(x_, (dim,))
    out = numba.carray(out_, (expanded,))
    expand(x, ints, out)
    return 0


@functools.cache
def callbacks() -> tuple[Any, Any]:
    """nutpie's two C callbacks (log density and gradient; expand), compiled or loaded.

    Compiled on first use in a process; Numba's cache on disk (next to this file,
    or under ``NUMBA_CACHE_DIR``) makes that a load in later processes.
    """
    u64, vp = numba.types.uint64, numba.types.voidptr
    logp = numba.cfunc(
        numba.types.int64(u64, _PTR, _PTR, _PTR, vp), cache=True, error_model="numpy"
    )(_logp_cfunc)
    expand_ = numba.cfunc(
        numba.types.int64(u64, u64, _PTR, _PTR, vp), cache=True, error_model="numpy"
    )(_expand_cfunc)
    return logp, expand_


# -- packing the data ----------------------------------------------------------------------
@dataclasses.dataclass
class _Builder:
    """Appends arrays to ``ints``/``floats`` and free blocks to the point."""

    ints: list[np.ndarray] = dataclasses.field(default_factory=list)
    floats: list[np.ndarray] = dataclasses.field(default_factory=list)
    n_ints: int = H_END
    n_floats: int = 0
    n_dim: int = 0
    blocks: list[tuple[str, tuple[int, ...], tuple[str, ...], bool]] = dataclasses.field(
        default_factory=list
    )

    def int_array(self, a: Any) -> int:
        a = np.ascontiguousarray(a, dtype=np.int64).ravel()
        at = self.n_ints
        self.ints.append(a)
        self.n_ints += a.size
        return at

    def float_array(self, a: Any) -> int:
        a = np.ascontiguousarray(a, dtype=np.float64).ravel()
        at = self.n_floats
        self.floats.append(a)
        self.n_floats += a.size
        return at

    def block(self, name: str, shape: tuple[int, ...], dim_names: tuple[str, ...]) -> int:
        """A free block of the point; a name ending in ``_log__`` is log-transformed."""
        at = self.n_dim
        self.blocks.append((name, shape, dim_names, name.endswith("_log__")))
        self.n_dim += math.prod(shape)
        return at


def pack(
    values: Mapping[str, np.ndarray],
    config: Mapping[str, Any],
    sizes: Mapping[str, int],
) -> tuple[np.ndarray, np.ndarray, list[tuple[str, tuple[int, ...], tuple[str, ...], bool]]]:
    """The kernel's ``ints`` and ``floats`` and the free blocks of the point.

    Parameters
    ----------
    values : mapping
        The sampler model's data (``TaskLibrary._data_values``).
    config : mapping
        The model configuration.
    sizes : mapping
        Lengths of the dims (task, phase, trial, the feature dims, axis, basis).

    Returns
    -------
    ints, floats : numpy.ndarray
    blocks : list of (name, shape, dims, log-transformed)
    """
    bld = _Builder()
    header = np.zeros(H_END, dtype=np.int64)
    n_g, n_p, n_r = sizes[dims.TASK], sizes[dims.PHASE], sizes[dims.TRIAL]
    for h, (kind, (_, fdim)) in zip((H_DIR, H_ORI), COUNT_KINDS.items(), strict=True):
        if f"n_{kind}" not in values:
            continue
        n_f = sizes[fdim]
        fixed = {v: f"{v}_{kind}_fixed" in values for v in ("base", "kappa0", "conc_mu")}
        nz = np.stack(
            [values[f"{kind}_nz_{c}"] for c in ("trial", "phase", "feature")], axis=-1
        ).astype(np.int64)
        header[h + K_PRESENT] = 1
        header[h + K_G], header[h + K_P], header[h + K_F], header[h + K_R] = n_g, n_p, n_f, n_r
        header[h + K_NNZ] = nz.shape[0]
        header[h + K_BASE_FREE] = not fixed["base"]
        header[h + K_KAPPA_FREE] = not fixed["kappa0"]
        header[h + K_CMU_FREE] = not fixed["conc_mu"]
        if not fixed["base"]:
            header[h + K_X_BASE] = bld.block(f"base_{kind}_raw", (n_p, n_f), (dims.PHASE, fdim))
        if not fixed["kappa0"]:
            header[h + K_X_KAPPA] = bld.block(f"kappa0_{kind}_log__", (), ())
        if not fixed["conc_mu"]:
            header[h + K_X_CMU] = bld.block(f"conc_mu_{kind}", (), ())
        tdims = (dims.TASK, dims.PHASE, fdim)
        header[h + K_X_RAW] = bld.block(f"theta_{kind}_raw", (n_g, n_p, n_f), tdims)
        header[h + K_X_EXP] = bld.block(f"theta_{kind}_raw_exp", (n_g, n_p, n_f), tdims)
        header[h + K_X_CONC] = bld.block(f"conc_{kind}_raw", (n_g, n_p), (dims.TASK, dims.PHASE))
        header[h + K_I_TOT] = bld.int_array(values["task_of_trial"])
        header[h + K_I_NZ] = bld.int_array(nz)
        header[h + K_F_N] = bld.float_array(values[f"n_{kind}"])
        header[h + K_F_CNT] = bld.float_array(values[f"{kind}_nz_count"])
        header[h + K_F_NC] = bld.float_array(values[f"theta_{kind}_noncentered"])
        header[h + K_F_CNC] = bld.float_array(values[f"conc_{kind}_noncentered"])
        base = values.get(f"base_{kind}_fixed", np.zeros((n_p, n_f)))
        header[h + K_F_BASE] = bld.float_array(np.broadcast_to(base, (n_p, n_f)))
        params = {
            **{k: float(config[k]) for k in K_PARAMS[:6]},
            "loglik_const": float(values[f"{kind}_loglik_const"]),
            "kappa0_fixed": float(values.get(f"kappa0_{kind}_fixed", 0.0)),
            "conc_mu_fixed": float(values.get(f"conc_mu_{kind}_fixed", 0.0)),
        }
        header[h + K_F_PAR] = bld.float_array([params[k] for k in K_PARAMS])
    if "traj_trial_noncentered" in values:
        h = H_TRAJ
        n_a, n_b = sizes[dims.AXIS], sizes[BASIS]
        student = config["likelihood"] == "student_t"
        header[h + T_PRESENT] = 1
        header[h + T_G], header[h + T_A], header[h + T_B], header[h + T_R] = n_g, n_a, n_b, n_r
        header[h + T_STUDENT] = int(student)
        header[h + T_X_Z] = bld.block("traj_task_z", (n_g, n_a, n_b), (dims.TASK, dims.AXIS, BASIS))
        header[h + T_X_SDT] = bld.block("traj_trial_sd_z_log__", (n_g, n_a), (dims.TASK, dims.AXIS))
        header[h + T_X_SDN] = bld.block("traj_noise_sd_z_log__", (n_g, n_a), (dims.TASK, dims.AXIS))
        header[h + T_X_RAW] = bld.block(
            "traj_trial_raw", (n_r, n_a, n_b), (dims.TRIAL, dims.AXIS, BASIS)
        )
        header[h + T_I_TOT] = bld.int_array(values["task_of_trial"])
        header[h + T_F_NC] = bld.float_array(values["traj_trial_noncentered"])
        if student:
            y = np.asarray(values["position_std"])
            header[h + T_OBS] = y.shape[0]
            header[h + T_I_TRO] = bld.int_array(values["trial_of_obs"])
            header[h + T_F_DESIGN] = bld.float_array(values["design"])
            header[h + T_F_Y] = bld.float_array(y)
            const = float(values["position_loglik_const"])
        else:
            header[h + T_F_R] = bld.float_array(values["traj_r_factor"])
            header[h + T_F_ZLS] = bld.float_array(values["traj_z_ls"])
            header[h + T_F_RSS] = bld.float_array(values["traj_rss"])
            header[h + T_F_NOBS] = bld.float_array(values["traj_n_obs"])
            const = float(values["traj_loglik_const"])
        params = {
            **{k: float(config[k]) for k in T_PARAMS if k in config},
            "loglik_const": const,
        }
        header[h + T_F_PAR] = bld.float_array([params[k] for k in T_PARAMS])
    # the log-transformed blocks, for expand
    spans: list[int] = []
    start = 0
    for _, shape, _, is_log in bld.blocks:
        size = math.prod(shape)
        if is_log:
            spans.extend([start, start + size])
        start += size
    header[H_EXPAND] = bld.int_array([len(spans) // 2, *spans])
    header[0] = header[1] = bld.n_dim
    ints = np.concatenate([header, *bld.ints])
    floats = np.concatenate([np.zeros(0), *bld.floats])
    return ints, floats, bld.blocks


# -- the model nutpie samples --------------------------------------------------------------
def _initial_centre(name: str, config: Mapping[str, Any]) -> float:
    """Where a free block's initial point is centred (the prior's centre, roughly)."""
    if name.startswith("kappa0_"):
        return float(config["kappa0_log_mu"])
    if name.startswith(("conc_mu_", "conc_")):
        return float(config["conc_log_mu"])
    if name == "traj_trial_sd_z_log__":
        return math.log(float(config["trial_sd_prior"]))
    if name == "traj_noise_sd_z_log__":
        return math.log(float(config["noise_sd_prior"]))
    return 0.0


@dataclasses.dataclass(frozen=True)
class DensityModel(CompiledPyMCModel):
    """nutpie's compiled model on this module's kernel and one fit's data."""

    ints: np.ndarray | None = None
    floats: np.ndarray | None = None
    blocks: tuple[tuple[str, tuple[int, ...], tuple[str, ...], bool], ...] = ()

    def with_data(self, **updates: Any) -> DensityModel:
        """Not supported: :func:`sampler_model` packs new data (in microseconds)."""
        raise TypeError("DensityModel has no shared data; build one with sampler_model()")

    def point_logp(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """Log density and gradient at a flat unconstrained point, through the C callback."""
        dbl = ctypes.POINTER(ctypes.c_double)
        proto = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_uint64, dbl, dbl, dbl, ctypes.c_void_p)
        fn = proto(self.compiled_logp_func.address)
        x = np.ascontiguousarray(x, dtype=np.float64)
        out, logp = np.zeros_like(x), np.zeros(1)
        code = fn(
            x.size,
            x.ctypes.data_as(dbl),
            out.ctypes.data_as(dbl),
            logp.ctypes.data_as(dbl),
            self.user_data.ctypes.data,
        )
        if code != 0:
            raise FloatingPointError(f"the log density failed at this point (code {code})")
        return float(logp[0]), out

    def point_dict(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The free blocks of a flat point, by the sampler model's value-variable names."""
        out, start = {}, 0
        for name, shape, _, _ in self.blocks:
            size = math.prod(shape)
            out[name] = np.asarray(x[start : start + size]).reshape(shape)
            start += size
        return out


def sampler_model(
    values: Mapping[str, np.ndarray],
    config: Mapping[str, Any],
    coords: Mapping[str, Any],
) -> DensityModel:
    """nutpie's model of one fit: the compiled kernel and these data.

    Parameters
    ----------
    values : mapping
        The sampler model's data (``TaskLibrary._data_values``).
    config : mapping
        The model configuration.
    coords : mapping
        The model's coordinates (``TaskLibrary._coords``); ``obs`` is not used.

    Returns
    -------
    DensityModel
    """
    import pandas as pd

    sizes = {k: len(v) for k, v in coords.items()}
    ints, floats, blocks = pack(values, config, sizes)
    ints.flags.writeable = False
    floats.flags.writeable = False
    table = np.asarray([ints.ctypes.data, ints.size, floats.ctypes.data, floats.size], np.int64)
    names = [n.removesuffix("_log__") for n, _, _, _ in blocks]
    shapes = [shape for _, shape, _, _ in blocks]
    slices, start = [], 0
    for shape in shapes:
        slices.append(slice(start, start + math.prod(shape)))
        start += math.prod(shape)
    flat = [
        f"{name}_{'.'.join(map(str, idx))}" if idx else name
        for name, shape, _, _ in blocks
        for idx in np.ndindex(*shape)
    ]
    centre = np.concatenate(
        [np.zeros(0), *(np.full(math.prod(s), _initial_centre(n, config)) for n, s, _, _ in blocks)]
    )

    def initial_point(seed: int | None = None) -> np.ndarray:
        # the prior centres jittered uniformly within +-1, as PyMC's jitter
        rng = np.random.default_rng(seed)
        return centre + rng.uniform(-1.0, 1.0, size=centre.size)

    logp_c, expand_c = callbacks()
    used = {d for _, _, block_dims, _ in blocks for d in block_dims}
    nut_coords = {k: pd.Index(v) for k, v in coords.items() if k in used}
    nut_coords["unconstrained_parameter"] = pd.Index(flat)
    return DensityModel(
        dims={n: d for n, (_, _, d, _) in zip(names, blocks, strict=True)},
        _n_dim=int(ints[0]),
        _coords=nut_coords,
        _shapes=dict(zip(names, shapes, strict=True)),
        compiled_logp_func=logp_c,
        compiled_expand_func=expand_c,
        initial_point_func=initial_point,
        shared_data={},
        user_data=table,
        n_expanded=int(ints[1]),
        shape_info=(names, slices, shapes),
        logp_func=None,
        expand_func=None,
        ints=ints,
        floats=floats,
        blocks=tuple(blocks),
    )
