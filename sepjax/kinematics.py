"""The state and the kinematics derived from it (MODEL.md §1, §5).

The state y = (q, q̇) is a (…, 12) array so RK4 works on one vector; read it
through ``Pose`` and ``Rates`` rather than by position:

q  = (x_u, y_u, eta1, x_s, y_s, eta2): the UUV centroid in A [m], its pitch
     [rad], the sub-vehicle centroid in the tube frame C [m] and its pitch
     relative to the tube [rad];
q̇  = (xd_u, yd_u, w1, xd_s, yd_s, w2): their rates [m/s, rad/s].
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp

from sepjax import geometry as geo

if TYPE_CHECKING:
    from sepjax.params import Params

N_STATE = 12


class Pose(NamedTuple):
    """q by name; each part has the shape of y less its last axis."""

    x_u: jnp.ndarray  # UUV centroid in A [m]
    y_u: jnp.ndarray
    eta1: jnp.ndarray  # UUV pitch [rad]
    x_s: jnp.ndarray  # sub-vehicle centroid in C [m]
    y_s: jnp.ndarray
    eta2: jnp.ndarray  # sub-vehicle pitch relative to the tube [rad]


class Rates(NamedTuple):
    """q̇ by name."""

    xd_u: jnp.ndarray  # [m/s]
    yd_u: jnp.ndarray
    w1: jnp.ndarray  # UUV pitch rate [rad/s]
    xd_s: jnp.ndarray  # [m/s]
    yd_s: jnp.ndarray
    w2: jnp.ndarray  # relative pitch rate [rad/s]


def pose(y) -> Pose:
    """The positions of a (…, 12) state or a (…, 6) q."""
    return Pose(*(y[..., i] for i in range(6)))


def rates(y) -> Rates:
    """The rates of a (…, 12) state, or of a (…, 6) q̇ itself."""
    off = 6 if y.shape[-1] == N_STATE else 0
    return Rates(*(y[..., off + i] for i in range(6)))


NAMES = Pose._fields + Rates._fields  # the order of y's last axis


def part(y, name: str):
    """One named part of a (…, 12) state, e.g. ``part(y, "eta2")``."""
    return y[..., NAMES.index(name)]


def positions(y):
    """q = y[..., :6]."""
    return y[..., :6]


def velocities(y):
    """q̇ = y[..., 6:]."""
    return y[..., 6:]


def state(q: Pose, qd: Rates):
    """Pack named parts into a (…, 12) state."""
    return jnp.stack([*q, *qd], axis=-1)


def sub_centroid_b(q, params: Params):
    """Sub-vehicle centroid relative to o_B in B: (x_la − y_s, y_la + x_s) [m]."""
    p = pose(q)
    return jnp.stack([params.tube.x - p.y_s, params.tube.y + p.x_s])


def uuv_velocity_b(q, qd):
    """UUV centroid velocity in B components [m/s]."""
    return geo.a_to_b(qd[:2], pose(q).eta1)


def sub_velocity_b(q, qd, params: Params):
    """Absolute sub-vehicle centroid velocity in B components [m/s]."""
    c = sub_centroid_b(q, params)
    r = rates(qd)
    return uuv_velocity_b(q, qd) + r.w1 * jnp.stack([-c[1], c[0]]) + jnp.stack([-r.yd_s, r.xd_s])


def absolute_kinematics(y, params: Params):
    """Both centroids' positions and velocities in A, and both absolute angular rates.

    Returns (r_u, v_u, r_s, v_s, omega_u, omega_s); lengths in m, rates in rad/s.
    """
    q, qd = positions(y), velocities(y)
    p, r = pose(y), rates(y)
    r_u, v_u = q[:2], qd[:2]
    r_s = r_u + geo.b_to_a(sub_centroid_b(q, params), p.eta1)
    v_s = geo.b_to_a(sub_velocity_b(q, qd, params), p.eta1)
    return r_u, v_u, r_s, v_s, r.w1, r.w1 + r.w2


def momentum(y, params: Params):
    """Total linear momentum in A [kg m/s] (2,) and angular momentum about the
    origin of A [kg m²/s], for checking conservation."""
    m_u, m_s = params.uuv.mass, params.sub.mass
    r_u, v_u, r_s, v_s, w_u, w_s = absolute_kinematics(y, params)
    linear = m_u * v_u + m_s * v_s
    angular = (
        params.uuv.inertia * w_u
        + params.sub.inertia * w_s
        + m_u * geo.cross(r_u, v_u)
        + m_s * geo.cross(r_s, v_s)
    )
    return linear, angular
