"""Equations of motion: conservation laws and an independent formulation."""

import jax
import numpy as np
import pytest
from conftest import make_params
from reference_model import Reference

from sepjax import integrate
from sepjax import kinematics as kin
from sepjax.dynamics import Switches, vector_field
from sepjax.kinematics import momentum

FREE = (
    "env.rho=0",
    "env.g=0",
    "uuv.alpha=0",
    "uuv.thrust=0",
    "uuv.elevator_moment=0",
    "uuv.added_mass=[0, 0, 0]",
)  # the hull's added mass is in kg, not scaled by rho


@pytest.mark.parametrize("mode", ["hard", "smooth"])
@pytest.mark.slow
def test_momentum_is_conserved_without_external_forces(mode):
    p = make_params(*FREE, f'sim.contact="{mode}"', "sim.duration=1.2")
    r = integrate.simulate(p)
    assert float(r.metrics.exit_time) < 1.2  # the launch ran through the tube
    assert float(np.max(r.metrics.max_comp_left)) > 2 * float(p.gaskets.preload)  # gaskets engaged
    ys = r.trajectory.y
    lin, ang = jax.vmap(lambda y: momentum(y, p))(ys)
    lin, ang = np.asarray(lin), np.asarray(ang)
    # Scale: the momenta the two bodies exchange, |m_s v_s| and |m_s r_s × v_s| at their peak.
    from sepjax.kinematics import absolute_kinematics

    _, _, r_s, v_s, _, _ = jax.vmap(lambda y: absolute_kinematics(y, p))(ys)
    m_s = float(p.sub.mass)
    lin_scale = m_s * np.max(np.linalg.norm(v_s, axis=1))
    r_s, v_s = np.asarray(r_s), np.asarray(v_s)
    ang_scale = m_s * np.max(np.abs(r_s[:, 0] * v_s[:, 1] - r_s[:, 1] * v_s[:, 0]))
    assert np.max(np.abs(lin - lin[0])) / lin_scale < 1e-9
    assert np.max(np.abs(ang - ang[0])) / ang_scale < 1e-9


def test_stage1_lock_keeps_the_sub_vehicle_fixed_in_the_tube():
    p = make_params("sim.duration=0.6")
    tr = integrate.simulate(p).trajectory
    locked = np.asarray(tr.stage) == 1
    y = np.asarray(tr.y)[locked]
    q, qd = kin.pose(y), kin.rates(y)
    np.testing.assert_array_equal(q.x_s, float(p.sub.tail_length))
    np.testing.assert_array_equal(np.stack([q.y_s, q.eta2, qd.xd_s, qd.yd_s, qd.w2]), 0.0)


@pytest.mark.slow
def test_interaction_forces_do_not_change_total_momentum_rate():
    """Instantaneous check in an arbitrary in-tube state: d/dt of the total momentum
    equals the external forces alone (zero when they are switched off)."""
    p = make_params(*FREE, 'sim.contact="hard"')
    y = kin.state(
        kin.Pose(0.3, -0.2, 0.15, 1.4, 0.004, -0.01), kin.Rates(1.0, 0.1, 0.2, 3.0, -0.05, 0.3)
    )
    sw = Switches(np.array(False), np.array(True), np.array(False))
    ydot = vector_field(0.0, y, (p, sw))
    _, jvp = jax.jvp(lambda y: momentum(y, p), (y,), (ydot,))
    lin_rate, ang_rate = jvp
    assert np.max(np.abs(lin_rate)) < 1e-8 * float(p.launch.force)
    assert abs(float(ang_rate)) < 1e-8 * float(p.launch.force)


@pytest.mark.slow
def test_agrees_with_an_independent_absolute_coordinate_model():
    """Plain numpy, absolute coordinates, DOP853 at rtol 1e-9 vs the JAX RK4 rollout.

    Added mass off (the reference has none; test_added_mass covers it), fins on
    so that their lift acts once the tail has left the tube.
    """
    # dt = 50 µs: at the default 100 µs RK4's own error in y_s is 1.4e-3 of its range
    # on the calibrated case (measured against dt/2), as large as the tolerance.
    hard_params = make_params(
        'sim.contact="hard"',
        "sim.duration=1.2",
        "sub.added_mass=false",
        "uuv.added_mass=[0, 0, 0]",
        "sub.fin_area=0.08",
        "sim.dt=5e-5",
        "sim.save_every=20",
    )
    r = integrate.simulate(hard_params)
    assert float(r.metrics.exit_time) < 1.2
    t = np.asarray(r.trajectory.t)
    q = np.asarray(r.trajectory.y)[:, :6]
    ref = Reference(hard_params).run(t, rtol=1e-9, atol=1e-10)
    span = q.max(axis=0) - q.min(axis=0)
    err = np.max(np.abs(ref - q), axis=0) / span
    assert np.all(err < 1e-3), err
