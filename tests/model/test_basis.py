"""The piecewise-quadratic basis: exact continuity, orthonormality, local polynomials."""

from __future__ import annotations

import numpy as np
import pytest

from motionpatterns.model import basis

BOUNDS = np.array([0.0, 0.2, 0.55, 1.0])


@pytest.mark.parametrize("k", [1, 2])
def test_c1_value_and_slope_continuous(k: int) -> None:
    edges = basis.segment_edges(BOUNDS, k)
    rng = np.random.default_rng(0)
    coef = rng.normal(size=basis.n_basis(edges.size - 1, "C1"))
    eps = 1e-7
    for knot in edges[1:-1]:
        left, right = basis.design(np.array([knot - eps, knot + eps]), edges) @ coef
        assert abs(left - right) < 1e-5
        dl = (
            (
                basis.design(np.array([knot - eps]), edges)
                - basis.design(np.array([knot - 2 * eps]), edges)
            )
            @ coef
            / eps
        )
        dr = (
            (
                basis.design(np.array([knot + 2 * eps]), edges)
                - basis.design(np.array([knot + eps]), edges)
            )
            @ coef
            / eps
        )
        assert abs(dl[0] - dr[0]) < 1e-3 * max(1.0, abs(dl[0]))


def test_c0_slope_may_jump_value_does_not() -> None:
    edges = basis.segment_edges(BOUNDS, 1)
    coef = np.zeros(basis.n_basis(edges.size - 1, "C0"))
    coef[3] = 1.0  # a linear hinge at the first knot
    eps = 1e-7
    x = basis.raw_basis(np.array([0.2 - eps, 0.2 + eps, 0.3]), edges, "C0")
    vals = x @ coef
    assert abs(vals[0] - vals[1]) < 1e-5
    assert vals[2] > vals[1]


def test_orthonormal_and_constant_first() -> None:
    edges = basis.segment_edges(BOUNDS, 2)
    grid = (np.arange(4000) + 0.5) / 4000
    x = basis.design(grid, edges)
    gram = x.T @ x / grid.size
    assert np.allclose(gram, np.eye(x.shape[1]), atol=2e-3)
    assert np.allclose(x[:, 0], 1.0)


@pytest.mark.parametrize("continuity", ["C1", "C0"])
def test_local_map_reproduces_curve(continuity: str) -> None:
    edges = basis.segment_edges(BOUNDS, 2)
    coef = np.random.default_rng(1).normal(size=basis.n_basis(edges.size - 1, continuity))
    lmap = basis.local_coefficient_map(edges, continuity)
    for s in range(edges.size - 1):
        u = np.linspace(0, 1, 7)
        t = edges[s] + u * (edges[s + 1] - edges[s])
        b0, b1, b2 = lmap[s] @ coef
        assert np.allclose(basis.design(t, edges, continuity) @ coef, b0 + b1 * u + b2 * u**2)


def test_block_design_matches_per_trial() -> None:
    t = np.tile(np.linspace(0, 1, 5), 3)
    trial = np.repeat(np.arange(3), 5)
    task = np.array([0, 0, 1])
    edges = [basis.segment_edges(BOUNDS, 1), basis.segment_edges(np.array([0, 0.5, 0.7, 1]), 1)]
    x = basis.block_design(t, trial, task, edges, "C1")
    nb = basis.n_basis(3, "C1")
    assert x.shape == (15, 3 * nb)
    assert np.allclose(x[10:, 2 * nb :], basis.design(t[10:], edges[1]))
    assert np.all(x[:5, nb:] == 0)
