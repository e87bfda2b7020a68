"""Metrics: the wall clearance of the whole body against a brute-force search."""

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import make_params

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


@pytest.mark.parametrize("x_s, y_s, eta2", [(2.0, 0.004, 0.01), (3.0, -0.01, -0.03),
                                            (4.5, 0.0, 0.05), (1.0, 0.012, -0.002)])  # fmt: skip
def test_body_gap_is_the_minimum_over_the_whole_body_inside_the_tube(x_s, y_s, eta2):
    # the geometry these stations were chosen for: a 3.49 m tube, 20 mm clearance
    params = make_params("sub.radius=0.25", "tube.radius=0.27", "sub.head_length=2.6")
    for left in (True, False):
        gap, station = mx.body_gap(
            jnp.array(x_s), jnp.array(y_s), jnp.array(eta2), params, left=left
        )
        assert float(gap) == pytest.approx(_brute_gap(x_s, y_s, eta2, params, left), abs=1e-7)
        assert 0 <= float(station) <= float(params.tube.length)
