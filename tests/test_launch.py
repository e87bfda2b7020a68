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


@pytest.mark.slow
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

    def step(k):
        sw = switches_at(k, jnp.zeros(12), jnp.asarray(False), p)
        return sw.thrust * (p.launch.force if sw.force is None else sw.force)

    held = jax.jit(jax.vmap(step))(jnp.arange(k0 - 2, k1 + 2))
    return float(jnp.sum(held)) * float(p.sim.dt)


@pytest.mark.slow
def test_the_push_delivers_the_profile_impulse():
    """Knots on steps: the midpoint rule gives the trapezoid impulse to rounding. A kink
    at u inside a step of Δt costs |Δslope| min(u, Δt − u)²/2 ≤ |Δslope| Δt²/8, so knots
    between steps stay within Σ |Δslope| Δt²/8 (a first-order rule would miss it by
    orders of magnitude)."""
    from sepjax.params import Launch

    flat = make_params(*SHORT)
    assert _delivered(flat) == pytest.approx(float(flat.launch.impulse), rel=1e-12)

    def shaped(t, f, dt):
        launch = Launch(profile="piecewise", times=t, forces=f, time=flat.launch.time)
        return flat.replace(launch=launch, sim=flat.sim.replace(dt=dt))

    f = (0.0, 2e5, 1.2e5, 3e4)
    on = shaped((0.0, 0.01, 0.035, 0.06), f, 2.5e-4)
    assert _delivered(on) == pytest.approx(float(on.launch.impulse), rel=1e-12)

    t = (0.0, 0.01013, 0.03507, 0.06)
    kinks = np.sum(np.abs(np.diff(np.diff(f) / np.diff(t))))
    for dt in (2e-4, 1e-4, 5e-5):
        off = shaped(t, f, dt)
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
    """d(pitch, load, exit speed)/d(knot forces) by forward and by reverse mode through
    the smooth rollout, along each knot, against central differences of the same
    program, 1e-4 relative."""
    p = _shaped("[0, 0.02, 0.04, 0.06]", "[1.2e5, 1.8e5, 1.5e5, 1.1e5]", 'sim.contact="smooth"')

    def metrics(forces):  # differentiated inside each program, as a user's code is
        m = rollout(p.replace(launch=p.launch.replace(forces=forces))).metrics
        return jnp.stack([m.soft_pitch, m.soft_load, m.exit_speed])

    run = jax.jit(metrics)
    tangent = jax.jit(lambda f, e: jax.jvp(metrics, (f,), (e,))[1])  # one program, 4 directions
    f0 = jnp.asarray(p.launch.forces)
    h = 50.0  # N, of forces near 1.5e5
    reverse = np.asarray(jax.jit(jax.jacrev(metrics))(f0))  # (3, 4)
    for i in range(4):
        e = jnp.zeros(4).at[i].set(1.0)
        d = tangent(f0, e)
        fd = (np.asarray(run(f0 + h * e)) - np.asarray(run(f0 - h * e))) / (2 * h)
        assert np.all(np.abs(fd) > 0), (i, fd)
        np.testing.assert_allclose(np.asarray(d), fd, rtol=1e-4, err_msg=str(i))
        # reverse mode too: the exit speed's gradient was NaN there before its
        # interpolation stopped reading the NaN-started previous step off the exit
        np.testing.assert_allclose(reverse[:, i], fd, rtol=1e-4, err_msg=str(i))


def _launch_space(p, **launch):
    from optimize import constraints, graded

    table = constraints.DesignTable.read(launch | {"vary": ["launch"]})
    n = int(p.gaskets.count)
    x0 = tuple(float(v) for v in np.asarray(p.gaskets.first + np.arange(n) * p.gaskets.spacing))
    k = tuple(float(v) for v in np.full(n, float(p.gaskets.stiffness)))
    knots = graded.knots_for(p, table)
    return graded.Space(
        n, float(p.tube.length), graded.STIFFNESS, 0.05, table.vary, x0, (k, k), *knots
    )


def test_every_shaped_design_vector_holds_the_impulse_on_the_step_grid():
    from optimize import graded

    p = make_params(*SHORT)
    space = _launch_space(p, max_push_s=0.1, launch_knots=6, max_thrust_N=2e5)
    assert space.size == 6
    t = np.asarray(space.knot_times)
    np.testing.assert_allclose(t / float(p.sim.dt), np.rint(t / float(p.sim.dt)), atol=1e-9)
    assert t[0] == 0 and t[-1] == pytest.approx(0.1)
    rng = np.random.default_rng(1)
    for scale in (0.1, 3.0, 30.0):
        lay = space.layout(jnp.asarray(rng.normal(0, scale, space.size)))
        q = graded.apply(p, lay)
        assert float(q.launch.impulse) == pytest.approx(float(p.launch.impulse), rel=1e-12)
        assert np.all(np.asarray(lay.knot_forces) >= 0)
    flat = space.layout(jnp.asarray(space.start(None, None, None)))
    np.testing.assert_allclose(flat.knot_forces, 8736.0 / 0.1, rtol=1e-12)
    assert float(space.launch_violations(flat)[0]) == pytest.approx(8736.0 / 0.1 / 2e5 - 1)
    # an impulse at least the config's: one more variable, never below it
    free = _launch_space(p, min_impulse_Ns=8736.0)
    assert free.size == graded.LAUNCH_KNOTS + 1
    for scale in (0.1, 3.0, 30.0):
        lay = free.layout(jnp.asarray(rng.normal(0, scale, free.size)))
        assert float(graded.apply(p, lay).launch.impulse) >= 8736.0 * (1 - 1e-12)
    start = free.layout(jnp.asarray(free.start(None, None, None, np.full(7, 2e5))))
    assert float(graded.apply(p, start).launch.impulse) == pytest.approx(2e5 * 0.06, rel=1e-12)
    # the config's own push, flat: its constant profile
    same = _launch_space(p).layout(jnp.zeros(graded.LAUNCH_KNOTS))
    np.testing.assert_allclose(same.knot_forces, float(p.launch.force), rtol=1e-12)


def test_the_push_never_outlasts_max_push_s_and_needs_a_shaped_launch():
    from optimize import constraints

    p = make_params(*SHORT)  # dt = 0.25 ms: 0.0801 s is 320.4 steps
    t = _launch_space(p, max_push_s=0.0801, launch_knots=5).knot_times
    assert t[-1] == pytest.approx(0.08) and t[-1] <= 0.0801
    table = constraints.DesignTable.read({"max_thrust_N": 2e5, "min_clearance_mm": 10.0})
    with pytest.raises(ValueError) as e:
        table.check_launch(False)
    assert str(e.value) == (
        "design.max_thrust_N = 200000.0: must be set only with --launch shaped (a shaped launch)"
    )
    table.check_launch(True)


@pytest.mark.parametrize(
    "table, needle",
    [
        (
            {"max_thrust_N": 1e5},
            "design.max_thrust_N = 100000.0: must be > impulse / push = 8736 N s / 0.06 s = 145600",
        ),
        ({"max_push_s": 0.7}, "design.max_push_s = 0.7: must be <= sim.duration - launch.time"),
        ({"launch_knots": 400}, "design.launch_knots = 400: must be an integer in [2, 64]"),
        ({"impulse_Ns": -1}, "design.impulse_Ns = -1: must be a number > 0"),
        (
            {"impulse_Ns": 9e3, "min_impulse_Ns": 8e3},
            "design.min_impulse_Ns = 8000.0: must be left out where design.impulse_Ns fixes",
        ),
    ],
)
def test_an_impossible_launch_table_is_one_line(table, needle):
    with pytest.raises(ValueError) as e:
        _launch_space(make_params(*SHORT), **table)
    assert str(e.value).startswith(needle) and "\n" not in str(e.value)


@pytest.mark.slow
def test_a_shaped_launch_run_keeps_its_limits_and_simulate_reproduces_it(tmp_path):
    """``python -m optimize --launch shaped`` on the short case, 2 steps, under a
    thrust cap below the free push's peaks and an exit-speed floor: the returned push
    holds the impulse, stays under the cap, and best.toml simulates to the reported
    metrics."""
    import json

    from optimize import cli

    cfg = tmp_path / "design.toml"
    cfg.write_text("[design]\nmax_thrust_N = 1.6e5\nmin_exit_speed_mps = 6.3\nlaunch_knots = 5\n")
    out = tmp_path / "run"
    sets = [a for s in SHORT for a in ("--set", s)]
    argv = [str(cfg), "--weight", "0.5", "--launch", "shaped", "--steps", "2", "--out", str(out)]
    assert cli.main([*argv, "--no-plots", *sets]) == 0
    r = json.loads((out / "result.json").read_text())
    assert r["launch"] == "shaped" and r["graded"]["feasible"]
    lay = r["graded"]["layout"]
    assert max(lay["launch_forces"]) <= 1.6e5  # 2 free steps here reach 189 kN
    assert lay["impulse_Ns"] == pytest.approx(8736.0, rel=1e-12)
    rows = {c["key"]: c for c in r["graded"]["constraints"]}
    assert set(rows) == {"min_exit_speed_mps", "max_thrust_N"}
    assert all(c["satisfied"] for c in rows.values())
    best = prepare(Config.load(out / "best.toml"))[0]
    assert best.launch.profile == "piecewise"
    m = simulate(best).metrics
    table = r["graded"]["table"]
    assert float(np.degrees(m.pitch_sub)) == pytest.approx(table["pitch_sub_deg"], rel=1e-9)
    assert float(m.exit_speed) == pytest.approx(table["exit_speed_mps"], rel=1e-9)
