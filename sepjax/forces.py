"""Forces and moments (MODEL.md §4; paper eqs 17–19, 29–34, 43–45).

Forces are returned in UUV-frame B components [N]; moments about the out-of-
plane axis [N m]. Interaction forces (launch thrust, gaskets) are returned as
forces on the sub-vehicle with their points of application, so that the UUV
receives the exact opposite at the same point (momentum conservation).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

from sepjax import geometry as geo

if TYPE_CHECKING:
    from sepjax.params import Params


def polyval(coeffs, x):
    """Σ c_k x^k for ascending coefficients."""
    return jnp.polyval(coeffs[::-1], x)


def weight(mass, eta1, g):
    """Weight −m g (sin η1, cos η1) in B."""
    return -mass * g * jnp.stack([jnp.sin(eta1), jnp.cos(eta1)])


def sub_buoyancy(eta1, eta2, xi_e, params: Params, locked):
    """Sub-vehicle buoyancy in B and its moment about the sub centroid (§4.1).

    Flooded tube: ρ g V_s at ξ_b = (l_s2 − l_s1)/2 always. Dry tube: only the
    exposed length [ξ_e, l_s2], nothing while locked.
    """
    s, rho, g = params.sub, params.env.rho, params.env.g
    area = jnp.pi * s.radius**2
    if params.tube.flooded:
        mag = rho * g * area * (s.tail_length + s.head_length)
        xi_b = 0.5 * (s.head_length - s.tail_length)
    else:
        mag = jnp.where(locked, 0.0, rho * g * area * (s.head_length - xi_e))
        xi_b = 0.5 * (xi_e + s.head_length)
    force = mag * jnp.stack([jnp.sin(eta1), jnp.cos(eta1)])
    return force, -xi_b * mag * jnp.sin(eta1 + eta2), xi_b


def uuv_hydro(v_b, eta1_dot, params: Params):
    """UUV hydrodynamic force in B and moment from the polynomial coefficients (§4.2)."""
    u_, rho = params.uuv, params.env.rho
    u, w = v_b[0], v_b[1]
    speed2 = u * u + w * w
    alpha = jnp.arctan2(-w, u)
    q_inf = 0.5 * rho * speed2
    lift = polyval(u_.cl, alpha) * q_inf * u_.ref_area
    drag = polyval(u_.cd, alpha) * q_inf * u_.ref_area
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    force = jnp.stack([-drag * ca + lift * sa, drag * sa + lift * ca])
    moment = polyval(u_.cm, alpha) * q_inf * u_.ref_area * u_.ref_length
    moment = moment + 0.5 * rho * jnp.sqrt(speed2) * u_.ref_area * u_.ref_length**2 * (
        u_.cmq * eta1_dot
    )
    return force, moment


def uuv_buoyancy(eta1, params: Params):
    """ρ g V_u (sin η1, cos η1) in B, at o_B."""
    mag = params.env.rho * params.env.g * params.uuv.volume
    return mag * jnp.stack([jnp.sin(eta1), jnp.cos(eta1)])


def launch_thrust(x_s, y_s, eta2, params: Params, force=None):
    """Thrust f along x_D on the sub-vehicle, in C, and its point (the tail centre) in C;
    ``force`` [N] where the profile sets it, else launch.force."""
    c2, s2 = jnp.cos(eta2), jnp.sin(eta2)
    f = params.launch.force if force is None else force
    l1 = params.sub.tail_length
    return f * jnp.stack([c2, s2]), jnp.stack([x_s - l1 * c2, y_s - l1 * s2])


def gasket_forces(x_s, y_s, eta2, params: Params, smooth: bool):
    """Per-slot gasket forces on the sub-vehicle (§4.5), each side shape (N_max,).

    Returns (f_left, f_right, comp_left, comp_right, geometry): f are the
    magnitudes k_e w_i s_x s_y δ ≥ 0 [N] (left pushes towards −y_C, right
    towards +y_C), comp the active compressions s_x s_y δ [m], geometry the
    raw (δ_L, δ_R, ξ_L, ξ_R, x_i).
    """
    g = params.gaskets
    x_i = geo.slot_positions(g)
    w_i = geo.slot_weights(g)
    d_l, d_r, xi_l, xi_r = geo.compressions(x_s, y_s, eta2, x_i, params)
    eps = params.sim.eps_compression
    act_l = geo.on_body(xi_l, params, smooth) * geo.step(d_l, eps, smooth) * d_l
    act_r = geo.on_body(xi_r, params, smooth) * geo.step(d_r, eps, smooth) * d_r
    k_l = g.stiffness * w_i
    k_r = k_l if g.stiffness_right is None else g.stiffness_right * w_i
    return k_l * act_l, k_r * act_r, act_l, act_r, (d_l, d_r, xi_l, xi_r, x_i)


def gasket_resultant(f_l, f_r, x_s, x_i, params: Params):
    """Net gasket force on the sub (in C), its moment about the sub centroid,
    and the moment about o_B of the opposite forces on the UUV.

    Every gasket force is along y_C, so only the contact's x_C (= x_i) sets
    the lever arms: about the sub centroid x_i − x_s, about o_B (in B, where
    the force is along x_B) the B-frame height y_la + x_i.
    """
    fy = f_r - f_l  # y_C components on the sub-vehicle
    force_c = jnp.stack([jnp.zeros_like(fy[0]), jnp.sum(fy)])
    moment_sub = jnp.sum((x_i - x_s) * fy)
    moment_uuv = -jnp.sum((params.tube.y + x_i) * fy)
    return force_c, moment_sub, moment_uuv


def gauss_legendre(n: int):
    """Nodes and weights on [−1, 1] (computed once at trace time)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return jnp.asarray(x), jnp.asarray(w)


def lift_force(u, w, area, slope):
    """Potential-flow (lift-like) normal force of a section moving at (u, w), along y_D.

    Slender-body theory, ½ ρ V² A C_Nα · ½ sin 2α with α = atan2(−w, u), is
    −½ ρ A C_Nα u w: written without the angle, so it is smooth at rest.
    Returned without the ρ [m²·(m/s)² per unit ρ].
    """
    return -0.5 * area * slope * u * w


def sub_hydro(v_s_b, omega_s, eta2, xi_e, raw_xi_e, params: Params, smooth: bool):
    """Exposed-length hydrodynamics of the sub-vehicle (§4.6), force in B and moment.

    ``v_s_b`` is the absolute centroid velocity in B components, ``omega_s``
    = η̇1 + η̇2. Three normal loads along y_D, each ``sub.*`` coefficient a
    config key:

    * cross-flow drag n(ξ) = −½ ρ (2 R_s) C_dc w|w| per unit length (Allen–Perkins),
      integrated over [ξ_e, l_s2] by Gauss–Legendre, or the tabulated c_n(α);
    * nose lift (slender-body theory, Munk): ``lift_force`` with the base
      area π R_s² and C_Nα = ``nose_lift_slope`` at the head. With
      ``sub.added_mass`` the Kirchhoff impulse already carries C_Nα = 2 of
      it (its Munk couple with the growth of the exposed length, see
      ``added_mass``), so only the remainder, (C_Nα − 2)/C_Nα of it, is added;
    * fin lift: ``fin_area`` × ``fin_lift_slope`` at the tail, once the tail
      has left the tube.

    Nose drag acts along x_D while any length is exposed.
    """
    s, rho = params.sub, params.env.rho
    c2, s2 = jnp.cos(eta2), jnp.sin(eta2)
    e_x = jnp.stack([-s2, c2])
    e_y = jnp.stack([-c2, -s2])
    u = jnp.dot(v_s_b, e_x)
    w0 = jnp.dot(v_s_b, e_y)
    nodes, weights = gauss_legendre(params.sim.quadrature_nodes)
    half = 0.5 * (s.head_length - xi_e)
    xi = xi_e + half * (nodes + 1.0)
    w = w0 + omega_s * xi
    if s.cn_table is None:
        n = -rho * s.radius * s.crossflow_cd * w * jnp.abs(w)  # ½ ρ (2 R_s) C_dc
    else:
        # n = ½ ρ V² (2 R_s) c_n(α), α = atan2(−w, u); V > 0 whenever the sub moves
        # with the UUV, and the floor keeps atan2's gradient finite at rest.
        v2 = u * u + w * w
        safe = v2 > 1e-24
        alpha = jnp.arctan2(-w, jnp.where(safe, u, 1.0))
        n = jnp.where(safe, rho * s.radius * v2 * s.cn_table(alpha), 0.0)
    normal = half * jnp.sum(weights * n)
    moment = half * jnp.sum(weights * xi * n)
    exposed = geo.step(s.head_length - raw_xi_e, params.sim.eps_station, smooth)
    area = jnp.pi * s.radius**2
    w_head = w0 + omega_s * s.head_length
    slope = s.nose_lift_slope - (2.0 if s.added_mass else 0.0)  # less the impulse's share
    nose = rho * lift_force(u, w_head, area, slope) * exposed
    fin_out = geo.step(-s.tail_length - raw_xi_e, params.sim.eps_station, smooth)
    w_tail = w0 - omega_s * s.tail_length
    fin = rho * lift_force(u, w_tail, s.fin_area, s.fin_lift_slope) * fin_out
    normal = normal + nose + fin
    moment = moment + s.head_length * nose - s.tail_length * fin
    axial = -0.5 * rho * s.axial_cd * area * u * jnp.abs(u) * exposed
    return axial * e_x + normal * e_y, moment
