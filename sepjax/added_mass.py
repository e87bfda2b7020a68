"""Added mass (optional; MODEL.md §2 ``uuv.added_mass``, ``sub.added_mass``).

The fluid's impulse is carried as part of the bodies' momentum, and the
force on a body is minus its rate of change (Kirchhoff), so bodies plus fluid
conserve momentum when every other external force is off:

* UUV, in B: impulse (X u, Z w) with (u, w) its body velocity, angular impulse
  M q about o_B. Force −(X a_x + (X − Z) q w, Z a_y + (X − Z) q u), moment
  −M q̇ + (X − Z) u w (the Munk moment).
* Sub-vehicle, strip theory on the exposed stations ξ ∈ [ξ_e, l_s2]: lateral
  added mass m' = ρ π R_s² per unit length, sections moving at
  w_ξ = w0 + ω ξ. Impulse Π e_y with Π = m'(Λ0 w0 + Λ1 ω), angular impulse
  about the centroid L = m'(Λ1 w0 + Λ2 ω), Λk = (l_s2^(k+1) − ξ_e^(k+1))/(k+1).
  Force −Π̇ e_y + ω Π e_x, moment −L̇ − u Π. Π̇ and L̇ include the growth of the
  exposed length (ξ̇_e), so the water a newly exposed section sets moving
  pushes back on the body.

Units: kg, kg m², m/s, N, N m.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp

from sepjax import geometry as geo
from sepjax import kinematics as kin

if TYPE_CHECKING:
    from sepjax.params import Params


def uuv_coefficients(params: Params):
    """(X_u̇, Z_ẇ, M_q̇): the added masses [kg, kg] and inertia [kg m²]."""
    a = jnp.asarray(params.uuv.added_mass)
    return a[0], a[1], a[2]


def uuv_velocity_terms(vel_b, q_rate, params: Params):
    """The acceleration-free part of the UUV's added-mass force (B) and moment."""
    x, z, _ = uuv_coefficients(params)
    u, w = vel_b[0], vel_b[1]
    force = -(x - z) * q_rate * jnp.stack([w, u])
    return force, (x - z) * u * w


def uuv_accelerations(force_b, moment, vel_b, q_rate, params: Params):
    """UUV body-frame acceleration a_B (2,) and η̈1 with its added mass."""
    x, z, m = uuv_coefficients(params)
    fv, mv = uuv_velocity_terms(vel_b, q_rate, params)
    mass = params.uuv.mass
    a = (force_b + fv) / jnp.stack([mass + x, mass + z])
    return a, (moment + mv) / (params.uuv.inertia + m)


def lambdas(xi_e, params: Params):
    l2 = params.sub.head_length
    return l2 - xi_e, 0.5 * (l2**2 - xi_e**2), (l2**3 - xi_e**3) / 3.0


def exposed_rate(q, qd, params: Params, smooth):
    """ξ_e and dξ_e/dt, through the same (smooth or hard) clamp the loads use."""

    def xi(x_s, eta2):
        return geo.exposed_start(x_s, eta2, params, smooth)[0]

    p, r = kin.pose(q), kin.rates(qd)
    return jax.jvp(xi, (p.x_s, p.eta2), (r.xd_s, r.w2))


def sub_axes(eta2):
    """e_x, e_y of the sub-vehicle (D frame) in B components."""
    c2, s2 = jnp.cos(eta2), jnp.sin(eta2)
    return jnp.stack([-s2, c2]), jnp.stack([-c2, -s2])


def sub_solve(force_b, moment, v_s_b, omega_s, eta2, xi_e, xi_e_dot, params: Params):
    """Absolute acceleration a_s (B, (2,)) and ω̇ = η̈1 + η̈2 of the sub-vehicle.

    ``force_b`` and ``moment`` are every other load on it (B components, about
    its centroid). Along e_x nothing changes; along e_y and in rotation the
    added mass couples: [[m + m'Λ0, m'Λ1], [m'Λ1, J + m'Λ2]] [a_y, ω̇] = rhs.
    """
    s = params.sub
    mp = params.env.rho * jnp.pi * s.radius**2
    e_x, e_y = sub_axes(eta2)
    u, w0 = jnp.dot(v_s_b, e_x), jnp.dot(v_s_b, e_y)
    l0, l1, l2 = lambdas(xi_e, params)
    d0 = -xi_e_dot
    d1, d2 = -xi_e * xi_e_dot, -(xi_e**2) * xi_e_dot
    pi = mp * (l0 * w0 + l1 * omega_s)
    f_v = -mp * (d0 * w0 + d1 * omega_s - l0 * omega_s * u) * e_y + omega_s * pi * e_x
    m_v = -mp * (d1 * w0 - l1 * omega_s * u + d2 * omega_s) - u * pi
    f = force_b + f_v
    mom = moment + m_v
    a11, a12, a22 = s.mass + mp * l0, mp * l1, s.inertia + mp * l2
    r1, r2 = jnp.dot(f, e_y), mom
    det = a11 * a22 - a12 * a12
    a_y = (a22 * r1 - a12 * r2) / det
    w_dot = (a11 * r2 - a12 * r1) / det
    a_x = jnp.dot(f, e_x) / s.mass
    return a_x * e_x + a_y * e_y, w_dot


def impulse(y, params: Params, switches_locked, smooth):
    """The fluid's added-mass impulse: linear in A (2,) and angular about A's origin."""
    q, qd = kin.positions(y), kin.velocities(y)
    p = kin.pose(y)
    eta1 = p.eta1
    r_u, _, r_s, _, w_u, w_s = kin.absolute_kinematics(y, params)
    x, z, m = uuv_coefficients(params)
    vb = kin.uuv_velocity_b(q, qd)
    p_u = geo.b_to_a(jnp.stack([x * vb[0], z * vb[1]]), eta1)
    linear = p_u
    angular = geo.cross(r_u, p_u) + m * w_u
    if params.sub.added_mass:
        mp = params.env.rho * jnp.pi * params.sub.radius**2
        xi_e, _ = geo.exposed_start(p.x_s, p.eta2, params, smooth)
        l0, l1, l2 = lambdas(xi_e, params)
        _, e_y = sub_axes(p.eta2)
        v_s = kin.sub_velocity_b(q, qd, params)
        w0 = jnp.dot(v_s, e_y)
        on = jnp.where(switches_locked, 0.0, 1.0)
        pi = on * mp * (l0 * w0 + l1 * w_s)
        p_s = geo.b_to_a(pi * e_y, eta1)
        linear = linear + p_s
        angular = angular + geo.cross(r_s, p_s) + on * mp * (l1 * w0 + l2 * w_s)
    return linear, angular
