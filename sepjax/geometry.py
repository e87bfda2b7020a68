"""Frames and gasket contact geometry (MODEL.md §1, §3; paper eqs 20–28).

Vectors are length-2 arrays; ``c_to_b`` maps tube-frame C components to the
UUV frame B (T_BC = R(π/2)). Lengths in m, angles in rad.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

if TYPE_CHECKING:
    from sepjax.params import Params


def c_to_b(v):
    """T_BC v: x_C = +y_B, y_C = −x_B."""
    return jnp.stack([-v[1], v[0]])


def b_to_a(v, eta1):
    """R(η1) v: UUV-frame components to inertial ones."""
    c, s = jnp.cos(eta1), jnp.sin(eta1)
    return jnp.stack([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def a_to_b(v, eta1):
    """R(η1)ᵀ v: inertial components to UUV-frame ones."""
    c, s = jnp.cos(eta1), jnp.sin(eta1)
    return jnp.stack([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def cross(a, b):
    """Planar cross product a × b (the b3 component)."""
    return a[0] * b[1] - a[1] * b[0]


def step(z, width, smooth: bool):
    """Unit step H(z), or the logistic σ(z/width) in smooth mode."""
    if smooth:
        return jax.nn.sigmoid(z / width)
    return jnp.where(z > 0, 1.0, 0.0)


def clamp(x, lo, hi, width, smooth: bool):
    """clamp(x, lo, hi), or a softplus-rounded clamp of corner width ``width``."""
    if not smooth:
        return jnp.clip(x, lo, hi)
    x = lo + width * jax.nn.softplus((x - lo) / width)
    return hi - width * jax.nn.softplus((hi - x) / width)


def slot_positions(gaskets):
    """x_i [m] of the max_count slots, shape (N_max,): ``gaskets.positions`` where
    given, else x_1 + (i − 1) Δl."""
    if gaskets.positions is not None:
        return gaskets.positions
    i = jnp.arange(gaskets.max_count)
    return gaskets.first + i * gaskets.spacing


def slot_weights(gaskets):
    """w_i, shape (N_max,): exactly 1 for i ≤ n and 0 beyond, or σ((n + ½ − i)/τ_n) relaxed."""
    i = jnp.arange(1, gaskets.max_count + 1)
    if gaskets.relaxed:
        return jax.nn.sigmoid((gaskets.count + 0.5 - i) / gaskets.count_width)
    return jnp.where(i <= gaskets.count + 1e-9, 1.0, 0.0)


def compressions(x_s, y_s, eta2, x_i, params: Params):
    """Left and right compressions δ_L, δ_R and body stations ξ_L, ξ_R, each (N,) [m]."""
    r_la, r_s = params.tube.radius, params.sub.radius
    l_e = params.natural_length
    t2, c2 = jnp.tan(eta2), jnp.cos(eta2)
    rise = (x_i - x_s) * t2  # axis height at x_C = x_i above y_s
    delta_l = l_e - r_la + y_s + rise + r_s / c2
    delta_r = l_e - r_la - y_s - rise + r_s / c2
    along = (x_i - x_s) / c2
    xi_l = along + r_s * t2
    xi_r = along - r_s * t2
    return delta_l, delta_r, xi_l, xi_r


def on_body(xi, params: Params, smooth: bool):
    """s_x = H(ξ + l_s1) H(l_s2 − ξ): the gasket's line meets the side wall."""
    w = params.sim.eps_station
    return step(xi + params.sub.tail_length, w, smooth) * step(
        params.sub.head_length - xi, w, smooth
    )


def tail_station(x_s, eta2, params: Params):
    """Tube-axis coordinate x_C of the tail centre, x_s − l_s1 cos η2 [m]."""
    return x_s - params.sub.tail_length * jnp.cos(eta2)


def exposed_start(x_s, eta2, params: Params, smooth: bool):
    """ξ_e = clamp((L_la − x_s)/cos η2, −l_s1, l_s2): first station beyond the exit [m]."""
    raw = (params.tube.length - x_s) / jnp.cos(eta2)
    s = params.sub
    return clamp(raw, -s.tail_length, s.head_length, params.sim.eps_station, smooth), raw
