"""optimize.loop's pieces that need no rollout: the rate schedule, the screen's
designs, the neighbouring counts and the pick among candidates."""

import numpy as np
import pytest

from optimize import design as dz
from optimize import loop
from sepjax import metrics as mx

BOUNDS = dz.Bounds(first=0.1, tube_length=3.0, count_min=3.0, count_max=12.0)


def test_the_rate_decays_by_a_cosine_from_lr_to_a_tenth_and_then_holds():
    rates = [loop.learning_rate(s, 0.1, 20) for s in range(0, 31)]
    assert rates[0] == pytest.approx(0.1, rel=1e-15)
    assert rates[10] == pytest.approx(0.1 * (0.1 + 0.9 * 0.5), rel=1e-15)  # half way
    assert rates[20] == pytest.approx(0.01, rel=1e-15)
    assert all(a > b for a, b in zip(rates[:20], rates[1:21]))
    assert rates[20:] == [rates[20]] * 11
    assert loop.learning_rate(5, 0.1, 0) == pytest.approx(0.1)  # no steps: no division by 0


def test_screen_designs_lie_in_the_box_with_every_count_on_the_full_tube_face():
    d = loop.screen_designs(BOUNDS, 16, seed=3)
    counts = np.arange(3, 13)
    assert d.shape == (len(counts) + 16, 3)
    k, n, sp = d.T
    assert np.all((BOUNDS.stiffness_min <= k) & (k <= BOUNDS.stiffness_max))
    assert np.all(n == np.round(n)) and np.all((3 <= n) & (n <= 12))
    assert np.all(BOUNDS.spacing_min - 1e-15 <= sp)
    assert np.all(sp <= BOUNDS.spacing_max(n) + 1e-15)
    face = d[: len(counts)]  # each integer count with its gaskets spread over the tube
    np.testing.assert_array_equal(face[:, 1], counts)
    np.testing.assert_allclose(face[:, 2], BOUNDS.spacing_max(counts), rtol=1e-15)
    np.testing.assert_array_equal(d, loop.screen_designs(BOUNDS, 16, seed=3))  # seeded
    assert not np.array_equal(d, loop.screen_designs(BOUNDS, 16, seed=4))


def test_neighbouring_counts_stay_in_bounds_and_shrink_the_spacing_to_fit():
    designs = np.array([[1e6, 12.0, BOUNDS.spacing_max(12.0)], [1e6, 3.0, 0.5]])
    up, down = loop.neighbour_counts(designs, BOUNDS)
    np.testing.assert_array_equal(up[:, 1], [12.0, 4.0])
    np.testing.assert_array_equal(down[:, 1], [11.0, 3.0])
    np.testing.assert_array_equal(up[:, 0], designs[:, 0])
    assert np.all(up[:, 2] <= BOUNDS.spacing_max(up[:, 1]) + 1e-15)
    assert down[0, 2] == designs[0, 2]  # fewer gaskets: the spacing still fits


def test_choose_takes_the_least_valid_j_and_falls_back_to_the_least_finite_one():
    j = np.array([[0.5, 0.2, 0.9, np.nan], [0.3, 0.1, np.inf, 0.4]])
    ok, strike = mx.OK, mx.OK + 1
    status = np.array([[ok, strike, ok, ok], [strike, strike, strike, strike]])
    assert list(loop.choose(j, status)) == [0, 1]  # row 1 has no valid candidate
    violation = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert list(loop.choose(j, status, violation)) == [2, 1]  # a limit missed rules 0 out
