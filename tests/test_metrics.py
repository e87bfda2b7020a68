"""Metrics: the wall clearance of the whole body against a brute-force search."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT, make_params

from sepjax import metrics as mx


def _brute_gap(x_s, y_s, eta2, params, left):
    """Sample the body's surface line densely; gap R_la − |y| where 0 ≤ x ≤ L_la."""
    s, t = params.sub, params.tube
    xi = np.linspace(-float(s.tail_length), float(s.head_length), 200001)
    c, n = np.cos(eta2), np.sin(eta2)
    side = 1.0 if left else -1.0
    x = x_s + xi * c - side * float(s.radius) * n
    y = y_s + xi * n + side * float(s.radius) * c
    inside = (x >= 0) & (x <= float(t.length))
    if not inside.any():
        return np.inf
    return float(np.min(float(t.radius) - side * y[inside]))


@pytest.mark.parametrize(
    "x_s, y_s, eta2",
    [(2.0, 0.004, 0.01), (3.0, -0.01, -0.03), (4.5, 0.0, 0.05), (1.0, 0.012, -0.002)],
)
def test_body_gap_is_the_minimum_over_the_whole_body_inside_the_tube(x_s, y_s, eta2):
    # the geometry these stations were chosen for: a 3.49 m tube, 20 mm clearance
    params = make_params("sub.radius=0.25", "tube.radius=0.27", "sub.head_length=2.6")
    for left in (True, False):
        gap, station = mx.body_gap(
            jnp.array(x_s), jnp.array(y_s), jnp.array(eta2), params, left=left
        )
        assert float(gap) == pytest.approx(_brute_gap(x_s, y_s, eta2, params, left), abs=1e-7)
        assert 0 <= float(station) <= float(params.tube.length)


def _two_high_passes(force, stage, gain):
    """The vibration filter written as two IIR high-passes (scipy.signal.lfilter), each
    started at rest on its input's value at the launch: an independent formulation."""
    from scipy.signal import lfilter

    launch = int(np.argmax(stage == 2))
    f = force[launch:]
    b, a = [1.0 - gain, -(1.0 - gain)], [1.0, -(1.0 - gain)]  # h_k = (1−g)(h_{k−1} + f_k − f_{k−1})
    h1 = lfilter(b, a, f, zi=[-(1.0 - gain) * force[launch - 1]])[0]
    h2 = lfilter(b, a, h1, zi=[0.0])[0]
    return h2[stage[launch:] == 2]


@pytest.mark.slow
def test_the_vibration_load_is_the_rms_of_the_twice_high_passed_wall_force():
    """At save_every = 1 the saved forces are the ones the metrics fold in: the RMS of
    their high-pass over stage 2 from the trajectory equals the in-rollout value."""
    from sepjax import integrate

    p = make_params(*SHORT, 'sim.contact="hard"', "sim.save_every=1")
    res = integrate.simulate(p)
    tr, m = res.trajectory, res.metrics
    stage = np.asarray(tr.stage)
    gain = -np.expm1(-float(p.sim.dt) / float(p.sim.vibration_tau))
    for force, got in ((tr.force_left, m.vibration_left), (tr.force_right, m.vibration_right)):
        high = _two_high_passes(np.asarray(force), stage, gain)
        want = np.sqrt(np.mean(high**2))
        assert float(got) == pytest.approx(want, rel=1e-2)
        assert 50.0 < want < 5e3  # a vibration of the order of the paper's, not a zero
        _, parts = mx.vibration_parts(
            np.asarray(force), stage, float(p.sim.dt), float(p.sim.vibration_tau)
        )
        np.testing.assert_allclose(
            parts[stage == 2], high, rtol=1e-9, atol=1e-9 * np.max(np.abs(high))
        )
    assert mx.SCALAR_OF["vibration_load_N"](m) == max(m.vibration_left, m.vibration_right)


@pytest.mark.slow
def test_the_vibration_load_has_the_derivative_of_central_differences():
    import jax

    from sepjax import integrate

    p = make_params(*SHORT, 'sim.contact="smooth"')

    def vib(k):
        g = p.gaskets.replace(stiffness=k)
        m = integrate.rollout(p.replace(gaskets=g)).metrics
        return jnp.stack([m.vibration_left, m.vibration_right])

    k0, h = 5e5, 5e5 * 1e-4
    ad = jax.jit(jax.jacfwd(vib))(jnp.asarray(k0))
    f = jax.jit(vib)
    fd = (f(jnp.asarray(k0 + h)) - f(jnp.asarray(k0 - h))) / (2 * h)
    assert np.all(np.abs(np.asarray(fd)) > 0)
    np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=1e-3)
