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
    expected = -1025 * float(p.sub.radius) * float(p.sub.crossflow_cd) * w0 * abs(w0) * length
    np.testing.assert_allclose(np.asarray(f) @ e_y, expected, rtol=1e-12)
    xi_c = 0.5 * float(p.sub.head_length - p.sub.tail_length)
    np.testing.assert_allclose(m, expected * xi_c, rtol=1e-12)


def test_lift_law_is_the_slender_body_potential_term_and_smooth_at_rest():
    """½ V² A C_Nα · ½ sin 2α, α = atan2(−w, u), for every quadrant of (u, w)."""
    import jax

    area, slope = 0.19635, 2.0
    for u, w in [(5.0, -1.0), (5.0, 1.0), (0.3, -2.0), (-1.0, 0.5), (1e-3, 0.0), (2.0, 0.0)]:
        a = np.arctan2(-w, u)
        want = 0.5 * (u * u + w * w) * area * slope * 0.5 * np.sin(2 * a)
        np.testing.assert_allclose(
            float(fz.lift_force(u, w, area, slope)), want, rtol=1e-12, atol=1e-15
        )
    g = jax.grad(lambda v: fz.lift_force(v[0], v[1], area, slope))(jnp.zeros(2))
    assert np.all(np.isfinite(np.asarray(g)))


def test_nose_lift_acts_at_the_head_with_the_kirchhoff_share_removed():
    """sub_hydro's nose term: the whole law without added mass; the law less −ρ π R² u w with it."""
    rho = 1025.0
    v_s = jnp.array([-1.0, 5.0])  # B frame: UUV moving forward, sub moving up the tube at η2 = 0
    out = {}
    for am in ("false", "true"):
        loads = []
        for slope in (0.0, 2.0):
            p = make_params(
                f"sub.added_mass={am}",
                f"sub.nose_lift_slope={slope}",
                "sub.crossflow_cd=0",
                "sub.axial_cd=0",
            )
            f, m = fz.sub_hydro(v_s, 0.0, 0.0, 1.0, 1.0, p, False)
            loads.append((np.asarray(f), float(m)))
        out[am] = loads
    area = np.pi * float(p.sub.radius) ** 2
    head = float(p.sub.head_length)
    e_y = np.array([-1.0, 0.0])
    u, w = 5.0, 1.0  # along e_x = (0, 1) and e_y = (−1, 0)
    law = float(fz.lift_force(u, w, area, 2.0)) * rho  # −ρ π R² u w: the impulse's own share
    f0, m0 = out["false"][0]
    f1, m1 = out["false"][1]
    np.testing.assert_allclose(f0, 0.0, atol=1e-12)
    np.testing.assert_allclose((f1 - f0) @ e_y, law, rtol=1e-12)
    np.testing.assert_allclose(m1 - m0, head * law, rtol=1e-12)  # at the head
    # With added mass the impulse carries C_Nα = 2: nothing is added at 2, the rest otherwise.
    fk, mk = out["true"][1]
    np.testing.assert_allclose(fk, 0.0, atol=1e-12)
    assert float(mk) == 0.0
    p = make_params("sub.nose_lift_slope=3", "sub.crossflow_cd=0", "sub.axial_cd=0")
    f3, m3 = fz.sub_hydro(v_s, 0.0, 0.0, 1.0, 1.0, p, False)
    np.testing.assert_allclose(np.asarray(f3) @ e_y, 0.5 * law, rtol=1e-12)
    np.testing.assert_allclose(float(m3), head * 0.5 * law, rtol=1e-12)
