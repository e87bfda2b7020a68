"""Gasket contact geometry (MODEL.md §3)."""

import jax.numpy as jnp
import numpy as np
from conftest import make_params

from sepjax import geometry as geo
from sepjax.params import with_slots


def test_centred_sub_vehicle_compresses_every_gasket_by_the_preload():
    p = make_params()
    x_i = geo.slot_positions(p.gaskets)
    d_l, d_r, xi_l, xi_r = geo.compressions(p.sub.tail_length, 0.0, 0.0, x_i, p)
    np.testing.assert_allclose(d_l, p.gaskets.preload, atol=1e-15)
    np.testing.assert_allclose(d_r, p.gaskets.preload, atol=1e-15)
    np.testing.assert_allclose(xi_l, x_i - p.sub.tail_length)


def test_compression_is_the_overlap_of_the_tilted_cylinder_with_the_gasket_tip():
    """Direct construction: the body's left/right surface lines cut x_C = x_i."""
    p = make_params()
    x_s, y_s, eta2 = 1.3, 0.003, 0.02
    x_i = jnp.array([0.4, 1.1, 2.5])
    d_l, d_r, xi_l, xi_r = geo.compressions(x_s, y_s, eta2, x_i, p)
    e = np.array([np.cos(eta2), np.sin(eta2)])
    n = np.array([-np.sin(eta2), np.cos(eta2)])
    tip = float(p.tube.radius - p.natural_length)
    for side, d, xi in ((1, d_l, xi_l), (-1, d_r, xi_r)):
        base = np.array([x_s, y_s]) + side * float(p.sub.radius) * n
        lam = (np.asarray(x_i) - base[0]) / e[0]
        y = base[1] + lam * e[1]
        np.testing.assert_allclose(xi, lam, atol=1e-14)
        np.testing.assert_allclose(d, side * (y - side * tip), atol=1e-14)


def test_plain_layout_weights_are_exact_and_relaxed_ones_tend_to_them():
    p = make_params("gaskets.count=7")
    np.testing.assert_array_equal(geo.slot_weights(p.gaskets), np.ones(7))  # exactly its slots
    p = with_slots(p, 40)
    w = np.asarray(geo.slot_weights(p.gaskets))
    np.testing.assert_array_equal(w, (np.arange(1, 41) <= 7).astype(float))
    relaxed = p.gaskets.replace(relaxed=True, count_width=0.01)
    np.testing.assert_allclose(geo.slot_weights(relaxed), w, atol=1e-12)


def test_smooth_clamp_tends_to_the_clamp():
    x = jnp.linspace(-3, 4, 71)
    for width in (1e-2, 1e-4):
        got = geo.clamp(x, -0.8866, 2.6, width, True)
        np.testing.assert_allclose(got, jnp.clip(x, -0.8866, 2.6), atol=width)
