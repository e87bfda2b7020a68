"""Force laws (MODEL.md §4)."""

import jax.numpy as jnp
import numpy as np
from conftest import make_params

from sepjax import forces as fz
from sepjax import geometry as geo


def test_uuv_drag_opposes_the_velocity_and_lift_is_normal_to_it():
    p = make_params("uuv.cl=[0.0, 1.9]", "uuv.cd=[0.07, 0.0, 1.5]")
    v = jnp.array([1.5, -0.2])  # w < 0: positive angle of attack
    f, _ = fz.uuv_hydro(v, 0.0, p)
    alpha = float(jnp.arctan2(0.2, 1.5))
    q = 0.5 * 1025 * float(v @ v) * 1.131
    vhat = np.asarray(v) / np.linalg.norm(v)
    np.testing.assert_allclose(-(np.asarray(f) @ vhat), (0.07 + 1.5 * alpha**2) * q, rtol=1e-12)
    lift_dir = np.array([-vhat[1], vhat[0]])
    np.testing.assert_allclose(np.asarray(f) @ lift_dir, 1.9 * alpha * q, rtol=1e-12)


def test_gasket_moment_on_the_uuv_is_the_moment_of_the_opposite_forces():
    p = make_params()
    f_l, f_r, *_, (d_l, d_r, _, _, x_i) = fz.gasket_forces(1.2, 0.002, 0.01, p, False)
    _, m_sub, m_uuv = fz.gasket_resultant(f_l, f_r, 1.2, x_i, p)
    l_e, r_la = p.natural_length, p.tube.radius
    expected = 0.0
    for f, y_c in ((-f_l, r_la - l_e + d_l), (f_r, -r_la + l_e - d_r)):
        point_b = np.stack([p.tube.x - y_c, p.tube.y + x_i], axis=1)
        force_b = np.stack([-np.asarray(f), np.zeros_like(f)], axis=1)  # (0, f) in C
        expected += np.sum(point_b[:, 0] * -force_b[:, 1] - point_b[:, 1] * -force_b[:, 0])
    np.testing.assert_allclose(m_uuv, expected, rtol=1e-12)
    assert float(jnp.sum(f_l) + jnp.sum(f_r)) > 0


def test_no_exposed_length_means_no_sub_hydrodynamics():
    p = make_params()
    xi_e, raw = geo.exposed_start(p.sub.tail_length - 1e-3, 0.0, p, False)
    f, m = fz.sub_hydro(jnp.array([2.0, 1.0]), 0.3, 0.0, xi_e, raw, p, False)
    np.testing.assert_array_equal(np.asarray(f), 0.0)
    assert float(m) == 0.0


def test_cross_flow_drag_on_a_fully_exposed_body_matches_the_closed_form():
    p = make_params()
    w0 = 0.7  # pure sideslip, no rotation: n = −ρ R_s C_dc w|w| over l_s1 + l_s2
    e_y = np.array([-1.0, 0.0])  # y_D in B at η2 = 0
    f, m = fz.sub_hydro(jnp.asarray(w0 * e_y), 0.0, 0.0, -p.sub.tail_length, -5.0, p, False)
    length = float(p.sub.tail_length + p.sub.head_length)
    expected = -1025 * 0.25 * 1.2 * w0 * abs(w0) * length
    np.testing.assert_allclose(np.asarray(f) @ e_y, expected, rtol=1e-12)
    xi_c = 0.5 * float(p.sub.head_length - p.sub.tail_length)
    np.testing.assert_allclose(m, expected * xi_c, rtol=1e-12)
