"""Trim for constant-speed sailing (MODEL.md §6): Newton's method in JAX.

Solves the stage-1 equations with every acceleration zero (and η̇1 = 0) for
the engine thrust T [N], the elevator moment M_δe [N m] and the angle of
attack α0 [rad] at the given speed U0 and pitch η10.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sepjax.dynamics import stage1_accelerations, uuv_external
from sepjax.integrate import initial_state
from sepjax.kinematics import positions, velocities
from sepjax.params import Gaskets, Sim

if TYPE_CHECKING:
    from sepjax.params import Params


class Trim(NamedTuple):
    thrust: jnp.ndarray  # T [N]
    elevator_moment: jnp.ndarray  # M_δe [N m]
    alpha: jnp.ndarray  # α0 [rad]
    residual: jnp.ndarray  # max |acceleration| of stage 1 at the solution [m/s², rad/s²]
    iterations: jnp.ndarray


def with_trim(params: Params, x):
    """``params`` with (thrust, elevator_moment, alpha) = x."""
    uuv = params.uuv.replace(thrust=x[0], elevator_moment=x[1], alpha=x[2])
    return params.replace(uuv=uuv)


def stage1_residual(x, params: Params):
    """Stage-1 accelerations (ẍ_u, ÿ_u, η̈1) at t = 0 for trim unknowns x = (T, M_δe, α0).

    The locked vector field's values, from the composite-body equations alone:
    the vector field would also trace (and discard) stages 2–3 at every one of
    Newton's several residual and Jacobian evaluations."""
    p = with_trim(params, x)
    y = initial_state(p)
    q, qd = positions(y), velocities(y)
    return stage1_accelerations(q, qd, p, *uuv_external(q, qd, p))[:3]


@jax.jit
def newton(params: Params, tol=1e-12, max_iter=50):
    """Newton's method for x = (T, M_δe, α0); traceable.

    Returns (x, max |residual|, iterations). Its derivative with respect to
    ``params`` is implicit, dx = −(∂r/∂x)⁻¹ (∂r/∂p) dp at the solution, so
    forward mode does not differentiate through the iterations.
    """
    return _newton(params, tol, max_iter)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1, 2))
def _newton(params: Params, tol, max_iter):
    jac = jax.jacfwd(stage1_residual)

    def cond(state):
        x, r, i = state
        return (jnp.max(jnp.abs(r)) > tol) & (i < max_iter) & jnp.all(jnp.isfinite(x))

    def body(state):
        x, r, i = state
        x = x - jnp.linalg.solve(jac(x, params), r)
        return x, stage1_residual(x, params), i + 1

    x0 = jnp.zeros(3)
    x, r, i = jax.lax.while_loop(cond, body, (x0, stage1_residual(x0, params), 0))
    return x, jnp.max(jnp.abs(r)), i


@_newton.defjvp
def _newton_jvp(tol, max_iter, primals, tangents):
    (params,), (d_params,) = primals, tangents
    x, res, it = _newton(params, tol, max_iter)
    j_x = jax.jacfwd(stage1_residual)(x, params)
    _, d_r = jax.jvp(lambda p: stage1_residual(x, p), (params,), (d_params,))
    d_x = -jnp.linalg.solve(j_x, d_r)
    return (x, res, it), (d_x, jnp.zeros_like(res), np.zeros(np.shape(it), jax.dtypes.float0))


_SIM, _GASKETS = Sim(), Gaskets()


def _shared(params: Params):
    """``params`` with the default ``Sim`` and ``Gaskets``: stage 1 reads neither
    (the sub-vehicle is locked), and their static fields (step count, contact mode,
    gasket slots) would otherwise compile a new trim solver for every run length
    and gasket count (a sweep over counts compiled the same program four times)."""
    return params.replace(sim=_SIM, gaskets=_GASKETS)


def solve(params: Params, tol: float = 1e-12, max_iter: int = 50) -> Trim:
    """Trim the UUV at ``params.uuv.speed`` and ``params.uuv.pitch``.

    Raises ``ValueError`` naming the residual when Newton does not converge.
    """
    x, res, it = newton(_shared(params), tol, max_iter)
    if not bool(jnp.isfinite(res)) or float(res) > tol:
        raise ValueError(
            f"trim: Newton did not converge in {int(it)} iterations (residual "
            f"{float(res):.3g} > {tol:g}); check uuv.speed, uuv.pitch and the coefficient "
            "polynomials uuv.cl, uuv.cd, uuv.cm, or give uuv.alpha, uuv.thrust and "
            "uuv.elevator_moment as numbers"
        )
    return Trim(x[0], x[1], x[2], res, it)


def apply(params: Params):
    """``params`` trimmed, and the Trim. The trim values are host scalars, as a
    config's own values are: a program that closes over ``params`` is then the same
    program whether the trim was solved here or read back from a written config
    (``--resume`` found its compiled programs in the cache only so)."""
    t = solve(params)
    x = [np.asarray(v, np.float64) for v in (t.thrust, t.elevator_moment, t.alpha)]
    return with_trim(params, x), t
