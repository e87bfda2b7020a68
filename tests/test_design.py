"""Design variables: the bounded reparametrisation of MODEL.md §8."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_params

from optimize import design as dz


def test_every_unconstrained_point_maps_inside_the_bounds():
    b = dz.Bounds.for_params(make_params())
    z = jax.random.normal(jax.random.PRNGKey(0), (2000, 2)) * 6
    n = jnp.arange(2000) % 39 + 2.0
    d = jax.vmap(dz.from_unconstrained, in_axes=(0, 0, None))(z, n, b)
    k, n, s = (np.asarray(a) for a in (d.stiffness, d.count, d.spacing))
    assert np.all((k >= 5e4) & (k <= 5e6))
    assert np.all((n >= 2) & (n <= 40))
    assert np.all(s >= 0.05 - 1e-15)
    # the n-th gasket never passes the exit
    assert np.all(b.first + (n - 1) * s <= b.tube_length + 1e-12)


def test_round_trip_and_the_top_spacing_puts_the_last_gasket_at_the_exit():
    b = dz.Bounds.for_params(make_params())
    d = dz.Design(jnp.array(3.1e5), jnp.array(17.0), jnp.array(0.11))
    back = dz.from_unconstrained(dz.to_unconstrained(d, b), d.count, b)
    for name in dz.NAMES:
        np.testing.assert_allclose(getattr(back, name), getattr(d, name), rtol=1e-12)
    n = 13.0
    assert b.first + (n - 1) * b.spacing_max(n) == pytest.approx(b.tube_length, rel=1e-15)


def test_default_bounds_follow_the_issue():
    b = dz.Bounds.for_params(make_params())
    assert (b.stiffness_min, b.stiffness_max, b.count_min, b.count_max, b.spacing_min) == (
        5e4,
        5e6,
        2.0,
        40.0,
        0.05,
    )


def test_bounds_that_cannot_hold_n_max_gaskets_are_refused():
    with pytest.raises(ValueError, match="spacing_min"):
        dz.Bounds(0.1, 2.8266, spacing_min=0.2, count_max=40.0)
    with pytest.raises(ValueError, match="stiffness bounds"):
        dz.Bounds(0.1, 2.8266, stiffness_min=1e6, stiffness_max=1e5)


def test_check_inside_names_the_variable_and_range():
    b = dz.Bounds.for_params(make_params())
    with pytest.raises(ValueError, match=r"^count = 41\.0: must be in \[2, 40\]$"):
        dz.check_inside(dz.Design(5e5, 41.0, 0.06), b)
    with pytest.raises(ValueError, match="spacing"):
        dz.check_inside(dz.Design(5e5, 20.0, 0.3), b)
