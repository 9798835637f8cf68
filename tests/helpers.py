"""Shared test helpers: a registry of friction laws to parametrize over, and tree_allclose."""

import equinox as eqx
import jax.numpy as jnp

import jaxfric as jf


def all_laws_dimensionless():
    """One instance of every law, in dimensionless velocity (the paper's example scale)."""
    exp = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=3.6)
    return {
        "exponential": exp,
        "rational": jf.RationalDecay(mu_inf=0.25, dmu=0.15, alpha=3.6),
        "cubic": jf.Cubic.from_exponential(exp),
        "popp_stelter": jf.PoppStelter(mu0=0.4, dmu=0.15, vm=1.2),
        "stribeck": jf.Stribeck(mu_c=0.25, mu_s=0.4, v_s=0.4, delta=2.0, viscous=0.01),
        "tabulated": jf.Tabulated(
            w=jnp.linspace(0.0, 2.0, 21),
            mu=0.25 + 0.15 * jnp.exp(-3.6 * jnp.linspace(0.0, 2.0, 21)),
        ),
    }


def all_laws_physical():
    """One instance of every law with velocities in m/s."""
    exp = jf.ExponentialDecay(mu_inf=0.25, dmu=0.15, alpha=2.0)
    w = jnp.array([0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0])
    return {
        "exponential": exp,
        "rational": jf.RationalDecay(mu_inf=0.25, dmu=0.15, alpha=2.0),
        "cubic": jf.Cubic.from_exponential(exp),
        "popp_stelter": jf.PoppStelter(mu0=0.4, dmu=0.15, vm=2.0),
        "stribeck": jf.Stribeck(mu_c=0.25, mu_s=0.4, v_s=0.7, delta=1.5, viscous=0.005),
        "tabulated": jf.Tabulated(w=w, mu=0.25 + 0.15 * jnp.exp(-2.0 * w)),
    }


def tree_allclose(x, y, *, rtol=1e-5, atol=1e-8):
    return eqx.tree_equal(x, y, typematch=True, rtol=rtol, atol=atol)


def central_difference(f, x, h=1e-6):
    """Central finite difference of scalar f at scalar x (float64)."""
    x = float(x)
    return (float(f(x + h)) - float(f(x - h))) / (2 * h)
