r"""The generalised (cubic) analysis of section 4: the coefficients $K_1, K_2, K_3$ of the
standard form (eq. 33), the linear map between friction parameters and those coefficients
(eq. 47), and the planes $S_1$, $S_2$ in friction-parameter space (eqs. 48-49).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike

from .._friction import _float_array
from .._oscillator import BeltOscillator
from .._report import ResultModule
from ._common import batch_shape, check_osc, check_scalar, flatten, map_points, unflatten


def _local_K(osc: BeltOscillator) -> Array:
    d = osc.law.derivatives(osc.V0, 3)
    return jnp.stack([2 * osc.D + d[1], -d[2] / 2, d[3] / 6])


def _local_K_point(osc, _):
    return _local_K(osc)


class CubicCoefficients(ResultModule):
    r"""The coefficients of the standard form $z'' + z = -K_1 z' - K_2 z'^2 - K_3 z'^3$ (eq. 33).

    For the cubic law (eq. 29) these are exact: $K_1 = 2D + k_1 + 2k_2V_0 + 3k_3V_0^2$,
    $K_2 = -(k_2 + 3k_3V_0)$, $K_3 = k_3$. For any other law they are the local cubic expansion
    of the friction about the operating point: $K_1 = 2D + \mu'(V_0)$ (the extended damping),
    $K_2 = -\mu''(V_0)/2$, $K_3 = \mu'''(V_0)/6$.

    Unpacks as a tuple: `K1, K2, K3 = jf.cubic_coefficients(osc)`.
    """

    K1: Array
    K2: Array
    K3: Array

    def __iter__(self):
        return iter((self.K1, self.K2, self.K3))


def cubic_coefficients(osc: BeltOscillator) -> CubicCoefficients:
    r"""$K_1, K_2, K_3$ of eq. (33) for any law (local cubic expansion about $w = V_0$).

    **Arguments:** `osc`, a [`jaxfric.BeltOscillator`][] (batched fields give arrays of the
    batch shape, the values of `jax.vmap`).

    **Returns:** a [`jaxfric.CubicCoefficients`][] (fields `K1`, `K2`, `K3`).
    """
    check_osc(osc)
    shape = batch_shape(osc)
    if shape == ():
        K = _local_K(osc)
    else:
        K = unflatten(map_points(_local_K_point, flatten(osc, shape)), shape)
        K = jnp.moveaxis(K, -1, 0)
    return CubicCoefficients(K1=K[0], K2=K[1], K3=K[2])


def _M(V0):
    V0 = _float_array(V0)
    one, zero = jnp.ones_like(V0), jnp.zeros_like(V0)
    return jnp.stack(
        [
            jnp.stack([one, 2 * V0, 3 * V0**2], -1),
            jnp.stack([zero, -one, -3 * V0], -1),
            jnp.stack([zero, zero, one], -1),
        ],
        -2,
    )


def K_from_k(k: ArrayLike, *, D: ArrayLike, V0: ArrayLike) -> Array:
    r"""The linear map $\kappa = M k + d$ of eq. (47) from friction parameters to averaging
    coefficients.

    $$\begin{pmatrix}K_1\\K_2\\K_3\end{pmatrix} =
      \begin{pmatrix}1 & 2V_0 & 3V_0^2\\ 0 & -1 & -3V_0\\ 0 & 0 & 1\end{pmatrix}
      \begin{pmatrix}k_1\\k_2\\k_3\end{pmatrix} + \begin{pmatrix}2D\\0\\0\end{pmatrix},
      \qquad \det M = -1.$$

    **Arguments:**

    - `k`: dimensionless $(k_1, k_2, k_3)$, shape `(..., 3)`.
    - `D`, `V0`: damping ratio and belt speed (broadcast against `k[..., 0]`).

    **Returns:** $(K_1, K_2, K_3)$, shape `(..., 3)`.
    """
    k = _float_array(k)
    if k.shape[-1:] != (3,):
        raise ValueError(f"k must have shape (..., 3) = (k1, k2, k3), got {k.shape}")
    D, V0 = _float_array(D), _float_array(V0)
    K = jnp.einsum("...ij,...j->...i", _M(V0), k)
    return K.at[..., 0].add(2 * D)


def k_from_K(K: ArrayLike, *, D: ArrayLike, V0: ArrayLike) -> Array:
    r"""Inverse of [`jaxfric.K_from_k`][] (eq. 47): $k = M^{-1}(\kappa - d)$, in closed form

    $k_3 = K_3$, $k_2 = -K_2 - 3 V_0 K_3$, $k_1 = K_1 - 2D - 2V_0 k_2 - 3V_0^2 k_3$.

    **Arguments:** `K` of shape `(..., 3)`, `D`, `V0`. **Returns:** `k`, shape `(..., 3)`.
    """
    K = _float_array(K)
    if K.shape[-1:] != (3,):
        raise ValueError(f"K must have shape (..., 3) = (K1, K2, K3), got {K.shape}")
    D, V0 = _float_array(D), _float_array(V0)
    k3 = K[..., 2]
    k2 = -K[..., 1] - 3 * V0 * k3
    k1 = K[..., 0] - 2 * D - 2 * V0 * k2 - 3 * V0**2 * k3
    return jnp.stack(jnp.broadcast_arrays(k1, k2, k3), -1)


class FrictionPlanes(ResultModule):
    r"""The planes $S_1 = 0$ ($K_1 = 0$, the Hopf border) and $S_2 = 0$ ($K_3 = 0$) in the space
    of dimensionless friction parameters $k = (k_1, k_2, k_3)$, eqs. (48)-(49), in Hessian normal
    form, so that $S_i(k)$ is the signed distance of $k$ from the plane.

    $S_1(k) = (2D + k_1 + 2V_0 k_2 + 3V_0^2 k_3) / \sqrt{1 + 4V_0^2 + 9V_0^4} = K_1/|n_1|$:
    positive on the side of the origin (for $D > 0$), i.e. where steady sliding is stable.
    $S_2(k) = k_3 = K_3$. Limit cycles exist only in the wedge $S_1 S_2 < 0$ (eq. 38).

    **Fields:** `normal1`, `offset1`, `normal2`, `offset2` with $S_i(k) = n_i\cdot k + c_i$
    ($|n_i| = 1$).
    """

    normal1: Array
    offset1: Array
    normal2: Array
    offset2: Array

    def S1(self, k: ArrayLike) -> Array:
        """Signed distance from the Hopf plane $K_1 = 0$ (eq. 48); `k` of shape `(..., 3)`."""
        return jnp.asarray(k) @ self.normal1 + self.offset1

    def S2(self, k: ArrayLike) -> Array:
        """Signed distance from the plane $K_3 = 0$ (eq. 49); `k` of shape `(..., 3)`."""
        return jnp.asarray(k) @ self.normal2 + self.offset2


def friction_planes(*, D: ArrayLike, V0: ArrayLike) -> FrictionPlanes:
    r"""The planes $S_1$, $S_2$ of eqs. (48)-(49) for scalar `D`, `V0`; see
    [`jaxfric.FrictionPlanes`][]; arrays raise a `ValueError` (one plane pair per call)."""
    check_scalar(D, "D", "friction_planes")
    check_scalar(V0, "V0", "friction_planes")
    D, V0 = _float_array(D), _float_array(V0)
    n1 = jnp.stack([jnp.ones_like(V0), 2 * V0, 3 * V0**2])
    norm = jnp.linalg.norm(n1)
    n2 = jnp.stack([jnp.zeros_like(V0), jnp.zeros_like(V0), jnp.ones_like(V0)])
    return FrictionPlanes(
        normal1=n1 / norm, offset1=2 * D / norm, normal2=n2, offset2=jnp.zeros_like(V0)
    )
