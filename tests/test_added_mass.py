"""Added mass: analytic accelerations, momentum with the fluid's impulse, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_params

from sepjax import added_mass as am
from sepjax import integrate
from sepjax import kinematics as kin
from sepjax.kinematics import momentum

AM = ("uuv.added_mass=[300.0, 2000.0, 5000.0]", "sub.added_mass=true")


def test_uuv_under_a_constant_force_accelerates_at_f_over_m_plus_ma():
    p = make_params(*AM)
    rest = jnp.zeros(2)
    for axis, extra in ((0, 300.0), (1, 2000.0)):
        f = jnp.zeros(2).at[axis].set(1000.0)
        a, eta1_dd = am.uuv_accelerations(f, 50.0, rest, 0.0, p)
        assert float(a[axis]) == pytest.approx(1000.0 / (5975.0 + extra), rel=1e-14)
        assert float(a[1 - axis]) == 0.0
        assert float(eta1_dd) == pytest.approx(50.0 / (9497.4 + 5000.0), rel=1e-14)


def test_sub_under_a_lateral_force_through_its_added_mass_centre_accelerates_at_f_over_m_plus_ma():
    p = make_params(*AM)
    xi_e = jnp.array(0.4)  # l_s2 − 0.4 m exposed
    l0, l1, _ = am.lambdas(xi_e, p)
    area = np.pi * float(p.sub.radius) ** 2
    m_a = 1025.0 * area * float(l0)
    eta2 = jnp.array(0.03)
    e_x, e_y = am.sub_axes(eta2)
    f = 500.0
    # The moment that makes the force act where the body plus its added mass
    # do not rotate: then the lateral equation is (m + m_a) a = F alone.
    moment = f * float(l1) * 1025.0 * area / (1195.0 + m_a)
    a, w_dot = am.sub_solve(f * e_y + 80.0 * e_x, moment, jnp.zeros(2), 0.0, eta2, xi_e, 0.0, p)
    assert float(jnp.dot(a, e_y)) == pytest.approx(f / (1195.0 + m_a), rel=1e-12)
    assert float(jnp.dot(a, e_x)) == pytest.approx(80.0 / 1195.0, rel=1e-12)  # no axial added mass
    assert abs(float(w_dot)) < 1e-15


def _free(*extra):
    """ρ > 0; gravity, buoyancy, drag, lift, engine, elevator off; added mass on.

    A nose-lift slope of 2 is exactly what the impulse carries, so nothing external remains.
    """
    return make_params(
        *AM,
        "env.g=0",
        "uuv.cl=[0.0]",
        "uuv.cd=[0.0]",
        "uuv.cm=[0.0]",
        "uuv.cmq=0",
        "sub.nose_lift_slope=2",
        "uuv.alpha=0",
        "uuv.thrust=0",
        "uuv.elevator_moment=0",
        "sub.crossflow_cd=0",
        "sub.axial_cd=0",
        "sim.duration=1.3",
        "sim.save_every=1",
        *extra,
    )


def _drift(contact, dt, *extra):
    """Largest change after release of the bodies' plus the fluid's linear and angular
    momentum, and the largest fluid impulse, over every step."""
    p = _free(f'sim.contact="{contact}"', f"sim.dt={dt}", *extra)
    r = integrate.simulate(p)
    assert np.isfinite(r.metrics.exit_time)  # it leaves the tube: the exposed length grows
    smooth = contact == "smooth"

    @jax.jit
    def totals(y, locked):
        def one(yk, lk):
            lin, ang = momentum(yk, p)
            flin, fang = am.impulse(yk, p, lk, smooth)
            return lin + flin, ang + fang, flin

        return jax.vmap(one)(y, locked)

    stage = np.asarray(r.trajectory.stage)
    lin, ang, fluid = (np.asarray(a) for a in totals(r.trajectory.y, jnp.asarray(stage == 1)))
    after = stage >= 2
    return (
        np.max(np.abs(lin[after] - lin[after][0])),
        np.max(np.abs(ang[after] - ang[after][0])),
        np.max(np.abs(fluid)),
    )


@pytest.mark.slow
def test_bodies_plus_fluid_impulse_conserve_momentum_to_rk4_order():
    """Smooth mode: the drift is RK4's truncation, falling 16× per halved step."""
    lin1, ang1, fluid = _drift("smooth", 2e-4)
    lin2, ang2, _ = _drift("smooth", 1e-4)
    assert fluid > 1000.0  # the water carries real momentum (kg m/s)
    assert lin2 < 1e-10 * fluid and ang2 < 1e-9 * fluid
    assert lin1 / lin2 > 12 and ang1 / ang2 > 12


@pytest.mark.slow
def test_hard_mode_momentum_drift_falls_with_the_step():
    """Hard mode: ξ_e's clamp has a kink when the tail exits, so RK4 drops to low order there.

    On a tube whose length minus l_s1 rounds just below l_s2 (3.4866 − 0.8866), so that the
    nose's exposure at the release is not a second kink: where it rounds onto l_s2 (the
    calibrated 2.8266 − 0.8866) the drift still falls, by 1.76 × per halved step.
    """
    geometry = ("sub.radius=0.25", "tube.radius=0.27", "sub.head_length=2.6")
    lin1, _, fluid = _drift("hard", 1e-4, *geometry)
    lin2, _, _ = _drift("hard", 5e-5, *geometry)
    assert lin2 < lin1 / 2 and lin1 < 1e-4 * fluid


@pytest.mark.slow
def test_gradients_with_added_mass_match_finite_differences():
    p = make_params(*AM, "sim.duration=1.1", 'sim.contact="smooth"')

    def pitch(k):
        final = integrate.rollout(p.replace(gaskets=p.gaskets.replace(stiffness=k))).final_state
        return jnp.abs(kin.part(final, "eta2"))

    # one compiled program gives the value (for the differences) and the derivative
    value_and_slope = jax.jit(lambda k: jax.jvp(pitch, (k,), (jnp.ones(()),)))
    g = float(value_and_slope(5e5)[1])
    fd = (float(value_and_slope(5e5 + 0.5)[0]) - float(value_and_slope(5e5 - 0.5)[0])) / 1.0
    assert np.isfinite(g) and g == pytest.approx(fd, rel=1e-4)
