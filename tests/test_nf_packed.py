"""The NF kernel's packed parameters and its Gamma product, held against the NamedTuple form and numpy.

- ``nf_pack``: the stage given the packed array (what the simulator hands over, ``Kernel.with_dt``)
  gives the NamedTuple stage's numbers bit for bit, for every combination of the optional terms;
- ``nf_rows_gamma``: ``V Gamma`` against numpy's product on seeded random symmetric matrices;
- the merged product (``c_merge``: the composite term joins the rows before the one product with
  Gamma) against the unmerged order of operations (two products), to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_nf_accuracy import random_spd, random_tsmodel

from nf_pin import NFAdaptiveController
from nf_pin.controllers.kernels.layout import buffer_size, stage_buffers
from nf_pin.controllers.kernels.nf import NFBasisParams, NFParams, NFPlainParams, nf_pack, nf_rows_gamma

#: The optional terms, one combination per case (the composite law's memory form and its gradient form, Gamma_c
#: the law's Gamma or its own).
TERMS = [
    {},
    {"warmup": (0.7, 0.05)},
    {"leak": "random"},
    {"gamma": "random", "leak": "random", "warmup": (0.7, 0.05)},
    {"composite": {"lam": 20.0, "kappa": 2.0, "memory": 0.0, "scale": "warmup"}, "warmup": (0.7, 0.05)},
    {"gamma": "random", "composite": {"lam": 30.0, "kappa": 1.5, "memory": 0.8, "onset": (0.1, 0.9)}},
    {"gamma": "random", "leak": "random", "composite": {"lam": 30.0, "kappa": 1.5, "memory": 1.5,
                                                         "gamma": "identity"}},
]


def _controller(case: int) -> NFAdaptiveController:
    rng = np.random.default_rng(900 + case)
    model = random_tsmodel(rng, 2 + case % 2, 3 + case % 3)
    na = NFAdaptiveController(model).n_a
    opts = dict(TERMS[case])
    if opts.get("gamma") == "random":
        opts["gamma"] = random_spd(rng, na)
    if opts.get("leak") == "random":
        opts["leak"] = rng.uniform(1e-3, 2.0, na)
    return NFAdaptiveController(model, sigma=0.05, rate_scale=0.3, rates=rng.uniform(50, 300, size=model.n), **opts)


def _stage(ker, params, x, n, k):
    R = np.zeros((k + 2, 4, n))
    rng = np.random.default_rng(k)
    R[k] = rng.normal(size=(4, n))
    B = np.full(buffer_size(n, x.size), np.nan)
    _, Xs, K, U, tau = stage_buffers(B, n)
    Xs[:] = x
    ker.law(1, k, B, R, np.zeros(0), params)
    # the discrete state (the composite memory, Kernel.discrete) has no derivative: the law does not write it
    return U[1].copy(), K[1, 2 * n:x.size - ker.discrete].copy(), tau.copy()


@pytest.mark.parametrize("case", range(len(TERMS)))
def test_the_packed_stage_is_the_namedtuple_stage(case):
    c = _controller(case)
    ker = c.kernel()
    assert isinstance(ker.params, NFPlainParams if case == 0 else NFBasisParams if c.uses_basis() else NFParams)
    rng = np.random.default_rng(case)
    n = c.n
    for k in (0, 700, 2400):
        z = np.concatenate([rng.normal(size=2 * n), (c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape))).ravel(),
                            rng.normal(size=c.state_size - 2 * n - n * c.n_a)])
        x = np.concatenate([rng.normal(size=2 * n), z])
        dt = 1e-3
        tuple_params = ker.params._replace(half_dt=0.5 * dt)
        packed = ker.with_dt(dt)
        assert isinstance(packed, np.ndarray) and packed.ndim == 1
        u0, dz0, tau0 = _stage(ker, tuple_params, x, n, k)
        u1, dz1, tau1 = _stage(ker, packed, x, n, k)
        np.testing.assert_array_equal(u1, u0, err_msg=f"k = {k}")
        np.testing.assert_array_equal(dz1, dz0, err_msg=f"k = {k}")
        np.testing.assert_array_equal(tau1, tau0, err_msg=f"k = {k}")
        assert np.abs(dz0).max() > 0


def test_nf_pack_refuses_an_array_of_the_wrong_rank():
    c = _controller(3)
    with pytest.raises(ValueError, match="gamma must be 2-D"):
        nf_pack(c.kernel().params._replace(gamma=np.ones(3)))


@pytest.mark.parametrize("n, na", [(1, 5), (2, 56), (3, 40)])
def test_rows_gamma_is_the_matrix_product(n, na):
    rng = np.random.default_rng(na)
    G = random_spd(rng, na)
    V = rng.normal(size=(n, na))
    dz = np.full(2 + n * na, np.nan)
    nf_rows_gamma(V, G, dz, 2, n)
    np.testing.assert_allclose(dz[2:].reshape(n, na), V @ G, rtol=1e-12, atol=1e-12 * np.abs(V @ G).max())
    assert np.isnan(dz[:2]).all()  # the rows only
    nf_rows_gamma(V, np.eye(1), dz, 2, n)  # the 1 x 1 placeholder: Gamma = I
    np.testing.assert_array_equal(dz[2:].reshape(n, na), V)


def test_the_merged_gamma_product_is_the_two_products(monkeypatch):
    """Gamma_c = Gamma: one product (rows + composite term) equals the kernel with Gamma_c a separate copy of Gamma
    (two products), to rounding (the kernel on the weights themselves, not in Gamma's basis)."""
    monkeypatch.setattr(NFAdaptiveController, "uses_basis", lambda self: False)
    c = _controller(5)
    ker = c.kernel()
    p = ker.params._replace(half_dt=5e-4)
    assert p.c_merge
    apart = p._replace(c_merge=False, c_gamma=p.gamma.copy())
    rng = np.random.default_rng(5)
    n = c.n
    z = np.concatenate([rng.normal(size=2 * n), (c.W_init * (1 + 0.3 * rng.normal(size=c.W_init.shape))).ravel(),
                        rng.normal(size=c.state_size - 2 * n - n * c.n_a)])
    x = np.concatenate([rng.normal(size=2 * n), z])
    u0, dz0, _ = _stage(ker, p, x, n, 1500)
    u1, dz1, _ = _stage(ker, apart, x, n, 1500)
    np.testing.assert_array_equal(u1, u0)
    np.testing.assert_allclose(dz1, dz0, rtol=1e-11, atol=1e-11 * np.abs(dz0).max())
