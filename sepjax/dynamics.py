"""Equations of motion of the three stages (MODEL.md §5; paper eqs 36, 41).

State y = (q, q̇), shape (12,), read by name through ``kinematics.pose`` and
``kinematics.rates``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp
import numpy as np

from sepjax import added_mass as am
from sepjax import forces as fz
from sepjax import geometry as geo
from sepjax.kinematics import (
    pose,
    positions,
    rates,
    sub_centroid_b,
    sub_velocity_b,
    uuv_velocity_b,
    velocities,
)

if TYPE_CHECKING:
    from sepjax.params import Params


class Switches(NamedTuple):
    """Discrete switches, decided once per RK4 step from its start (§7)."""

    locked: jnp.ndarray  # stage 1: sub-vehicle locked in the tube
    thrust: jnp.ndarray  # launch thrust acts
    latched: jnp.ndarray  # stage 3: tail has left the tube; tube forces off
    force: jnp.ndarray | float | None = None  # the step's thrust [N]; None: launch.force


class Aux(NamedTuple):
    """What the metrics need from one evaluation (gasket slots are (N_max,))."""

    force_left: jnp.ndarray  # per-slot force magnitude [N]
    force_right: jnp.ndarray
    comp_left: jnp.ndarray  # active compression s_x s_y δ [m]
    comp_right: jnp.ndarray
    delta_left: jnp.ndarray  # raw compression δ [m]
    delta_right: jnp.ndarray
    xi_left: jnp.ndarray  # body station of the contact [m]
    xi_right: jnp.ndarray


def uuv_external(q, qd, params: Params):
    """Forces on the UUV other than the interaction, in B, and its moment."""
    eta1, u = pose(q).eta1, params.uuv
    hydro_f, hydro_m = fz.uuv_hydro(uuv_velocity_b(q, qd), rates(qd).w1, params)
    force = (
        fz.weight(u.mass, eta1, params.env.g)
        + hydro_f
        + fz.uuv_buoyancy(eta1, params)
        + jnp.stack([u.thrust, 0.0])
    )
    return force, u.elevator_moment + hydro_m


def stage1_accelerations(q, qd, params: Params, uuv_force, uuv_moment):
    """Composite-body accelerations (eq 41): returns q̈ with the sub's part zero."""
    m_u, m_s = params.uuv.mass, params.sub.mass
    eta1, w1 = pose(q).eta1, rates(qd).w1
    p = jnp.stack([params.tube.x, params.tube.y + params.sub.tail_length])
    g_s = fz.weight(m_s, eta1, params.env.g)
    b_s, _, xi_b = fz.sub_buoyancy(eta1, 0.0, params.sub.tail_length, params, True)
    p_b = p + jnp.stack([0.0, xi_b])
    m = m_u + m_s
    x_a, z_a, m_a = am.uuv_coefficients(params)
    f_v, m_v = am.uuv_velocity_terms(uuv_velocity_b(q, qd), w1, params)
    j = params.uuv.inertia + params.sub.inertia + m_s * jnp.dot(p, p) + m_a
    f = uuv_force + g_s + b_s + m_s * w1**2 * p + f_v
    mom = uuv_moment + geo.cross(p, g_s) + geo.cross(p_b, b_s) + m_v
    # Eliminate a_u from [[diag(m + X, m + Z), m_s k×p], [m_s p×, j]] (X = Z = 0
    # without UUV added mass).
    mx, mz = m + x_a, m + z_a
    eta1_dd = (mom + m_s * (p[1] * f[0] / mx - p[0] * f[1] / mz)) / (
        j - m_s**2 * (p[1] ** 2 / mx + p[0] ** 2 / mz)
    )
    a_u = (f - m_s * eta1_dd * jnp.stack([-p[1], p[0]])) / jnp.stack([mx, mz])
    zero = jnp.zeros(3)
    return jnp.concatenate([geo.b_to_a(a_u, eta1), eta1_dd[None], zero])


def interaction(q, params: Params, switches: Switches, smooth: bool):
    """Thrust plus gaskets on the sub-vehicle: force in B, moment on the sub,
    moment on the UUV (opposite forces at the same points), and the Aux."""
    x_s, y_s, eta2 = pose(q)[3:]
    f_l, f_r, c_l, c_r, (d_l, d_r, xi_l, xi_r, x_i) = fz.gasket_forces(
        x_s, y_s, eta2, params, smooth
    )
    tube_on = jnp.where(switches.latched, 0.0, 1.0)
    f_l, f_r, c_l, c_r = f_l * tube_on, f_r * tube_on, c_l * tube_on, c_r * tube_on
    g_force_c, g_moment_sub, g_moment_uuv = fz.gasket_resultant(f_l, f_r, x_s, x_i, params)

    thrust_on = jnp.where(switches.thrust & ~switches.latched, 1.0, 0.0)
    t_force_c, t_point_c = fz.launch_thrust(x_s, y_s, eta2, params, switches.force)
    t_force_c = t_force_c * thrust_on
    t_point_b = jnp.stack([params.tube.x, params.tube.y]) + geo.c_to_b(t_point_c)
    t_moment_uuv = geo.cross(t_point_b, -geo.c_to_b(t_force_c))

    force_b = geo.c_to_b(g_force_c + t_force_c)
    aux = Aux(f_l, f_r, c_l, c_r, d_l, d_r, xi_l, xi_r)
    return force_b, g_moment_sub, g_moment_uuv + t_moment_uuv, aux


def stage23_accelerations(
    q, qd, params: Params, switches, smooth, uuv_force, uuv_moment, inter=None
):
    """Newton–Euler for each body (eq 36): q̈ and the Aux. ``inter`` is
    ``interaction(q, …)`` where the caller has it already."""
    m_s = params.sub.mass
    p, r = pose(q), rates(qd)
    eta1, x_s, eta2, w1 = p.eta1, p.x_s, p.eta2, r.w1
    if inter is None:
        inter = interaction(q, params, switches, smooth)
    f_int, m_int_sub, m_int_uuv, aux = inter

    a_u, eta1_dd = am.uuv_accelerations(
        uuv_force - f_int, uuv_moment + m_int_uuv, uuv_velocity_b(q, qd), w1, params
    )

    xi_e, raw = geo.exposed_start(x_s, eta2, params, smooth)
    v_s = sub_velocity_b(q, qd, params)
    h_force, h_moment = fz.sub_hydro(v_s, w1 + r.w2, eta2, xi_e, raw, params, smooth)
    b_force, b_moment, _ = fz.sub_buoyancy(eta1, eta2, xi_e, params, False)
    g_s = fz.weight(m_s, eta1, params.env.g)
    f_s, m_s_total = g_s + h_force + b_force + f_int, h_moment + b_moment + m_int_sub
    if params.sub.added_mass:
        xi_e_dot = am.exposed_rate(q, qd, params, smooth)[1]
        a_s, w_dot = am.sub_solve(f_s, m_s_total, v_s, w1 + r.w2, eta2, xi_e, xi_e_dot, params)
    else:
        a_s, w_dot = f_s / m_s, m_s_total / params.sub.inertia

    xd_s, yd_s = r.xd_s, r.yd_s
    px, py = sub_centroid_b(q, params)
    known = jnp.stack(
        [
            -2 * w1 * xd_s - eta1_dd * py - w1**2 * px,
            -2 * w1 * yd_s + eta1_dd * px - w1**2 * py,
        ]
    )
    rel = a_s - a_u - known  # = (−ÿ_s, ẍ_s)
    eta2_dd = w_dot - eta1_dd
    qdd = jnp.concatenate([geo.b_to_a(a_u, eta1), jnp.stack([eta1_dd, rel[1], -rel[0], eta2_dd])])
    return qdd, aux


# The sub-vehicle's rates are held at zero while it is locked.
_LOCKED_RATES = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])


def locked_field(t, y, args):
    """ẏ in stage 1 (the composite body, eq 41), shape (12,); ``args = (params, switches)``."""
    del t
    params, _ = args
    q, qd = positions(y), velocities(y)
    uuv_force, uuv_moment = uuv_external(q, qd, params)
    qdd = stage1_accelerations(q, qd, params, uuv_force, uuv_moment)
    return jnp.concatenate([qd * _LOCKED_RATES, qdd])


def free_field(t, y, args, inter=None):
    """ẏ in stages 2–3 (eq 36), shape (12,). ``inter`` is ``contact(y, args)`` where
    the caller has it already (the first RK4 stage of a step)."""
    del t
    params, switches = args
    q, qd = positions(y), velocities(y)
    uuv_force, uuv_moment = uuv_external(q, qd, params)
    qdd, _ = stage23_accelerations(
        q, qd, params, switches, params.sim.smooth, uuv_force, uuv_moment, inter
    )
    return jnp.concatenate([qd, qdd])


def contact(y, args):
    """``interaction`` at y: the thrust and gasket loads and the Aux the metrics read."""
    params, switches = args
    return interaction(positions(y), params, switches, params.sim.smooth)


def vector_field_aux(t, y, args):
    """ẏ = f(t, y) with the Aux of this evaluation, in whichever stage
    ``switches.locked`` says; ``args = (params, switches)``."""
    del t  # autonomous within a step: time enters only through the switches
    params, switches = args
    smooth = params.sim.smooth
    q, qd = positions(y), velocities(y)
    uuv_force, uuv_moment = uuv_external(q, qd, params)
    qdd23, aux = stage23_accelerations(q, qd, params, switches, smooth, uuv_force, uuv_moment)
    qdd1 = stage1_accelerations(q, qd, params, uuv_force, uuv_moment)
    locked = switches.locked
    qdd = jnp.where(locked, qdd1, qdd23)
    qd_out = jnp.where(locked, qd * _LOCKED_RATES, qd)
    return jnp.concatenate([qd_out, qdd]), aux


def vector_field(t, y, args):
    """ẏ = f(t, y, args) for ``args = (params, switches)``, shape (12,)."""
    return vector_field_aux(t, y, args)[0]
