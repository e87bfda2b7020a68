"""The objective J (MODEL.md §9): smooth maxima, baseline, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from optimize import design as dz
from optimize import objective as ob
from sepjax import integrate


@pytest.fixture(scope="module")
def setup(short_params):
    return ob.with_mode(short_params, "smooth"), ob.baseline(short_params, 0.5)


@pytest.mark.slow
def test_smooth_maxima_tend_to_the_hard_maxima_as_the_temperature_falls(short_params):
    m_hard = integrate.simulate(short_params).metrics
    gaps_p, gaps_f = [], []
    for r in (0.1, 0.01, 0.001, 0.0001):
        tau = (r * float(m_hard.pitch_sub), r * float(m_hard.peak_load))
        m = integrate.simulate(short_params, temperature=tau).metrics
        gaps_p.append(float(m.pitch_sub - m.soft_pitch) / float(m.pitch_sub))
        gaps_f.append(float(m.peak_load - m.soft_load) / float(m.peak_load))
    # a time-weighted log-mean-exp lies below the maximum and closes on it
    assert all(g >= -1e-12 for g in gaps_p + gaps_f)
    assert all(a > b for a, b in zip(gaps_p, gaps_p[1:]))
    assert all(a > b for a, b in zip(gaps_f, gaps_f[1:]))
    assert gaps_p[-1] < 2e-3 and gaps_f[-1] < 2e-3


@pytest.mark.slow
def test_baseline_scores_one_in_both_modes(short_params):
    d0 = dz.of_params(short_params)
    for contact in ("smooth", "hard"):
        obj = ob.baseline(short_params, 0.3, contact=contact)
        t = ob.evaluate(d0, ob.with_mode(short_params, contact), obj)
        assert float(t.objective) == pytest.approx(1.0, abs=1e-12)
        assert float(t.penalty) == 0.0


DESIGNS = [
    (5e5, 20.0, (2.8266 - 0.2) / 19),
    (1.2e6, 12.4, 0.2),
    (2e5, 31.7, 0.08),
]  # in a 2.8266 m tube


# The gradient tests share one compiled value_and_grad (float64 design leaves, as
# --evaluate passes them; weakly typed floats would compile another): one worker.
@pytest.mark.xdist_group("objective-gradient")
@pytest.mark.parametrize("design", DESIGNS)
@pytest.mark.slow
def test_gradient_matches_central_finite_differences(setup, design):
    params, obj = setup
    t, g = ob.value_and_grad_jit(dz.Design(*np.asarray(design, np.float64)), params, obj)

    def j(x):  # J from the same compiled program as the gradient
        return ob.value_and_grad_jit(dz.Design(*np.asarray(x, np.float64)), params, obj)[
            0
        ].objective

    x = np.array(design)
    for i, name in enumerate(dz.NAMES):
        e = np.zeros(3)
        e[i] = 1e-6 * x[i]
        fd = (float(j(x + e)) - float(j(x - e))) / (2 * e[i])
        assert float(getattr(g, name)) == pytest.approx(fd, rel=1e-4), name
    # Gaskets enter and leave contact within this run: some slot is loaded in
    # stage 2 and later unloaded while the sub-vehicle is still in the tube.
    tr = integrate.simulate(dz.apply(params, dz.Design(*np.asarray(design, np.float64)))).trajectory
    in_tube = np.asarray(tr.stage) == 2
    comp = np.asarray(tr.compression_right)[in_tube]
    loaded = comp.max(axis=0) > 1e-4
    released = comp[-1] < 1e-6
    assert np.any(loaded & released)


@pytest.mark.xdist_group("objective-gradient")
@pytest.mark.slow
def test_reverse_mode_through_the_checkpointed_scan_equals_forward_mode(setup):
    params, obj = setup
    d = dz.Design(*np.array([7e5, 18.6, 0.15]))  # float64, as the other gradient tests
    _, g_fwd = ob.value_and_grad_jit(d, params, obj)
    g_rev = jax.jit(jax.grad(lambda d: ob.terms(d, params, obj).objective))(d)
    for name in dz.NAMES:
        np.testing.assert_allclose(getattr(g_rev, name), getattr(g_fwd, name), rtol=1e-9)


@pytest.mark.slow
def test_penalties_grow_with_negative_clearance_and_a_gasket_past_the_exit(short_params):
    p = ob.with_mode(short_params, "hard")
    obj = ob.baseline(short_params, 0.5, contact="hard")
    soft = ob.evaluate(
        dz.Design(5e4, 2.0, 0.05), p, obj
    )  # two soft gaskets: the body hits the wall
    assert float(soft.metrics.min_clearance) < 0 and float(soft.penalty) > 1
    m = soft.metrics
    assert np.isfinite(m.wall_time)
    out = ob.penalty(m._replace(min_clearance=jnp.array(1.0)), dz.Design(5e5, 20.0, 0.2), p)
    assert float(out) > 0  # 0.1 + 19 × 0.2 m is past the 3.4866 m tube


def test_limits_are_data_an_unset_one_adds_nothing_and_a_broken_one_its_square(short_params):
    """An Objective with [design] limits has the pytree of one without (the values are
    data, NaN where unset), so the optimiser's programs serve both; an unset limit adds
    exactly 0 to the penalty, a broken one PENALTY x its squared normalised violation."""
    free = ob.Objective(0.5, 1.0, 1.0, 1.0, 1.0)
    limited = ob.Objective(0.5, 1.0, 1.0, 1.0, 1.0, ob.limit_row({"min_clearance_mm": 30.0}))
    assert jax.tree_util.tree_structure(free) == jax.tree_util.tree_structure(limited)
    assert [np.shape(a) for a in jax.tree_util.tree_leaves(free)] == [
        np.shape(a) for a in jax.tree_util.tree_leaves(limited)
    ]
    assert limited.limits() == {"min_clearance_mm": 30.0} and free.limits() == {}
    p = ob.with_mode(short_params, "hard")
    d = dz.of_params(p)
    m = integrate.simulate(dz.apply(p, d)).metrics
    a, b = ob.score(m, d, p, free), ob.score(m, d, p, limited)
    assert float(a.penalty) == float(ob.penalty(m, d, p)) and float(a.violation) == -np.inf
    g = (30.0 - 1e3 * float(m.min_clearance)) / 30.0
    assert g > 0  # the short case's own layout keeps 12.4 mm
    assert float(b.violation) == pytest.approx(g, rel=1e-12)
    assert float(b.penalty - a.penalty) == pytest.approx(ob.PENALTY * g**2, rel=1e-12)


def test_objective_weight_is_validated():
    with pytest.raises(ValueError, match=r"weight = 1\.5: must be in \[0, 1\]"):
        ob.Objective(1.5, 1.0, 1.0, 1.0, 1.0)


@pytest.mark.slow
def test_default_temperature_is_used_by_plain_simulate(short_params):
    from sepjax import metrics as mx

    m = integrate.simulate(short_params).metrics
    assert np.isfinite(float(m.soft_pitch)) and float(m.stage2_duration) > 0
    assert float(m.soft_pitch) <= float(m.pitch_sub)
    # the smooth maxima are those of metrics.DEFAULT_TEMPERATURE, and another one differs
    given = integrate.simulate(short_params, temperature=mx.DEFAULT_TEMPERATURE).metrics
    hotter = integrate.simulate(short_params, temperature=(1e-3, 1000.0)).metrics
    assert float(given.soft_pitch) == float(m.soft_pitch)  # the same program: bit for bit
    assert float(given.soft_load) == float(m.soft_load)
    assert float(hotter.soft_pitch) != float(m.soft_pitch)
    assert float(hotter.soft_load) != float(m.soft_load)
