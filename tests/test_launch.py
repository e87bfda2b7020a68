"""Shaped launch profiles (MODEL.md §4.4): the knots, the impulse a rollout delivers,
the constant profile as a flat one, and the gradient with respect to knot forces."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import tomli_w
from conftest import SHORT, assert_same_program_results, make_params

from sepjax.case import prepare
from sepjax.config import Config, ConfigError, as_run
from sepjax.integrate import launch_steps, rollout, simulate, switches_at

PIECEWISE = 'launch.profile="piecewise"'


def _shaped(times, forces, *more):
    return make_params(*SHORT, PIECEWISE, f"launch.times={times}", f"launch.forces={forces}", *more)


@pytest.mark.parametrize(
    "sets, needle",
    [
        (
            ["launch.times=[0, 0.06]"],
            'launch.times = [0.0, 0.06]: must be given only with launch.profile = "piecewise"',
        ),
        ([PIECEWISE], 'launch.times = None: must be a list of knots where launch.profile = "pi'),
        (
            [PIECEWISE, "launch.times=[0, 0.05, 0.04]", "launch.forces=[1, 2, 3]"],
            "launch.times[2] = 0.04: must be > launch.times[1] = 0.05 s (knot times increase)",
        ),
        (
            [PIECEWISE, "launch.times=[0.01, 0.06]", "launch.forces=[1, 2]"],
            "launch.times[0] = 0.01: must be 0 (the first knot is the release, t_0)",
        ),
        (
            [PIECEWISE, "launch.times=[0, 0.06]", "launch.forces=[1e5, -2]"],
            "launch.forces = [100000.0, -2.0]: must be >= 0 N",
        ),
        (
            [PIECEWISE, "launch.times=[0, 0.06]", "launch.forces=[1, 2, 3]"],
            "launch.forces = [1.0, 2.0, 3.0]: must be a list of 2 values, one per launch.times",
        ),
        (
            [PIECEWISE, "launch.times=[0, 1.8]", "launch.forces=[1, 2]"],
            "launch.times[1] = 1.8: must be <= sim.duration - launch.time = 1.5 s (the push ends",
        ),
        (['launch.profile="ramp"'], "launch.profile = 'ramp': must be 'constant' or 'piecewise'"),
    ],
)
def test_bad_knots_give_one_line_naming_the_key(sets, needle):
    with pytest.raises(ConfigError) as e:
        prepare(Config.load(None, sets))
    assert "\n" not in str(e.value)
    assert needle in str(e.value)


def test_a_shaped_profile_is_written_back_runnable(tmp_path):
    p = prepare(
        Config.load(
            None, [PIECEWISE, "launch.times=[0, 0.02, 0.09]", "launch.forces=[5e4, 1.2e5, 0]"]
        )
    )[0]
    written = as_run(p)["launch"]
    assert written["profile"] == "piecewise" and written["duration"] == pytest.approx(0.09)
    path = tmp_path / "config.toml"
    path.write_text(tomli_w.dumps(as_run(p)))
    q = prepare(Config.load(path))[0]
    np.testing.assert_array_equal(q.launch.forces, [5e4, 1.2e5, 0])
    np.testing.assert_array_equal(q.launch.times, [0, 0.02, 0.09])
    assert q.launch.impulse == pytest.approx(0.5 * (5e4 + 1.2e5) * 0.02 + 0.5 * 1.2e5 * 0.07)


def _delivered(p) -> float:
    """Σ over the push's steps of the thrust each step holds × Δt [N s]."""
    k0, k1 = (int(v) for v in launch_steps(p))
    y = jnp.zeros(12)
    dt = float(p.sim.dt)
    total = 0.0
    for k in range(k0 - 2, k1 + 2):
        sw = switches_at(jnp.asarray(k), y, jnp.asarray(False), p)
        f = p.launch.force if sw.force is None else sw.force
        total += float(sw.thrust) * float(f) * dt
    return total


def test_the_push_delivers_the_profile_impulse():
    """Knots on steps: the midpoint rule gives the trapezoid impulse to rounding. A kink
    at u inside a step of Δt costs |Δslope| min(u, Δt − u)²/2 ≤ |Δslope| Δt²/8, so knots
    between steps stay within Σ |Δslope| Δt²/8 (a first-order rule would miss it by
    orders of magnitude)."""
    on = _shaped("[0, 0.01, 0.035, 0.06]", "[0, 2e5, 1.2e5, 3e4]")
    assert _delivered(on) == pytest.approx(float(on.launch.impulse), rel=1e-12)
    flat = make_params(*SHORT)
    assert _delivered(flat) == pytest.approx(float(flat.launch.impulse), rel=1e-12)

    t, f = np.array([0, 0.01013, 0.03507, 0.06]), np.array([0, 2e5, 1.2e5, 3e4])
    kinks = np.sum(np.abs(np.diff(np.diff(f) / np.diff(t))))
    for dt in (2e-4, 1e-4, 5e-5):
        off = _shaped(str(t.tolist()), str(f.tolist()), f"sim.dt={dt}")
        err = abs(_delivered(off) - float(off.launch.impulse))
        assert 0 < err <= kinks * dt**2 / 8, (dt, err, kinks * dt**2 / 8)


@pytest.mark.slow
def test_a_flat_piecewise_profile_is_the_constant_one():
    """Two programs (the thrust read from launch.force, or interpolated between equal
    knots each step): the same rollout to 1e-12."""
    a = simulate(make_params(*SHORT))
    b = simulate(_shaped("[0, 0.02, 0.06]", "[145600, 145600, 145600]"))
    assert_same_program_results(a, b)
    assert bool(a.ok) and np.isfinite(float(a.metrics.pitch_sub))


@pytest.mark.slow
def test_the_gradient_in_the_knot_forces_matches_central_differences():
    """d(pitch, load)/d(knot forces) by forward mode through the smooth rollout, along
    each knot, against central differences of the same program, 1e-4 relative."""
    p = _shaped("[0, 0.02, 0.04, 0.06]", "[1.2e5, 1.8e5, 1.5e5, 1.1e5]", 'sim.contact="smooth"')

    @jax.jit
    def metrics(forces):
        m = rollout(p.replace(launch=p.launch.replace(forces=forces))).metrics
        return jnp.stack([m.soft_pitch, m.soft_load, m.exit_speed])

    f0 = jnp.asarray(p.launch.forces)
    h = 50.0  # N, of forces near 1.5e5
    for i in range(4):
        e = jnp.zeros(4).at[i].set(1.0)
        _, d = jax.jvp(metrics, (f0,), (e,))
        fd = (np.asarray(metrics(f0 + h * e)) - np.asarray(metrics(f0 - h * e))) / (2 * h)
        assert np.all(np.abs(fd) > 0), (i, fd)
        np.testing.assert_allclose(np.asarray(d), fd, rtol=1e-4, err_msg=str(i))
