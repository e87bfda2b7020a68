"""The named state view and the absolute kinematics built on it."""

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import kinematics as kin
from sepjax.params import Params


def test_pose_and_rates_name_the_state_and_pack_back():
    y = np.arange(24.0).reshape(2, 12)
    p, r = kin.pose(y), kin.rates(y)
    assert p.eta1.tolist() == [2.0, 14.0] and p.x_s.tolist() == [3.0, 15.0]
    assert r.w1.tolist() == [8.0, 20.0] and r.w2.tolist() == [11.0, 23.0]
    assert kin.rates(kin.velocities(y)).xd_u.tolist() == [6.0, 18.0]
    np.testing.assert_array_equal(kin.state(p, r), y)
    assert kin.part(y, "yd_s").tolist() == [10.0, 22.0]
    assert kin.NAMES[3] == "x_s" and len(kin.NAMES) == kin.N_STATE


def test_absolute_sub_velocity_is_the_time_derivative_of_its_position():
    params = Params()
    y = jnp.array([0.3, -0.2, 0.17, 1.1, 0.004, 0.01, 1.2, 0.1, 0.05, 2.0, -0.03, 0.2])

    def r_s(y):
        return kin.absolute_kinematics(y, params)[2]

    ydot = jnp.concatenate([kin.velocities(y), jnp.zeros(6)])
    _, drift = jax.jvp(r_s, (y,), (ydot,))
    np.testing.assert_allclose(drift, kin.absolute_kinematics(y, params)[3], rtol=1e-12)
