"""Gradients of every friction law at w = 0 (the stick line) against finite differences, in w
and in every parameter (replaces the check that they are merely finite)."""

import equinox as eqx
import jax
import numpy as np
import pytest
from helpers import all_laws_dimensionless, all_laws_physical
from jax.flatten_util import ravel_pytree


LAWS = {f"dimless-{k}": v for k, v in all_laws_dimensionless().items()}
LAWS.update({f"phys-{k}": v for k, v in all_laws_physical().items()})
# the physical set repeats the checks at other scales: in the slow suite
NAMES = [pytest.param(k, marks=pytest.mark.slow) if k.startswith("phys-") else k for k in LAWS]


@pytest.mark.parametrize("name", NAMES)
def test_slope_at_w_zero_matches_one_sided_difference(name):
    law = LAWS[name]
    f = lambda w: float(law(w))
    h = 1e-5
    # laws live on w >= 0: a second-order one-sided difference (error O(h^2))
    fd = (-3 * f(0.0) + 4 * f(h) - f(2 * h)) / (2 * h)
    g = float(jax.grad(lambda w: law(w))(0.0))
    delta = float(getattr(law, "delta", 1.0))
    if delta != round(delta):
        # Stribeck with non-integer delta > 1: (w/v_s)^delta is not smooth at 0, the
        # difference converges like sqrt(h); the closed-form slope there is the viscous term
        assert abs(g - float(law.viscous)) <= 1e-12
        fd2 = (-3 * f(0.0) + 4 * f(1e-9) - f(2e-9)) / 2e-9
        assert abs(fd2 - g) < abs(fd - g)
        return
    assert abs(g - fd) <= 1e-6 * max(1.0, abs(fd)), (g, fd)
    assert abs(float(law.slope(0.0)) - fd) <= 1e-6 * max(1.0, abs(fd))


@pytest.mark.parametrize("name", NAMES)
def test_parameter_gradients_at_w_zero_match_central_differences(name):
    law = LAWS[name]
    params, static = eqx.partition(law, eqx.is_inexact_array)
    flat, unravel = ravel_pytree(params)
    flat = np.asarray(flat, np.float64)
    if name.endswith("tabulated"):
        # the knot speeds fix the domain [w_0, w_n]; only the tabulated values are free here
        free = np.arange(flat.size // 2, flat.size)
    else:
        free = np.arange(flat.size)

    def mu0(x):
        return eqx.combine(unravel(x), static)(0.0)

    grad = np.asarray(jax.grad(mu0)(jax.numpy.asarray(flat)))
    for i in free:
        h = 1e-6 * max(1.0, abs(flat[i]))
        e = np.zeros_like(flat)
        e[i] = h
        fd = (float(mu0(flat + e)) - float(mu0(flat - e))) / (2 * h)
        assert abs(grad[i] - fd) <= 1e-6 * max(1.0, abs(fd)), (i, grad[i], fd)
