"""RK4 rollout: convergence order, smooth → hard, recompilation, determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT, assert_same_program_results, make_params

from sepjax import integrate, stepform
from sepjax import metrics as mx
from sepjax.dynamics import Switches, vector_field_aux
from sepjax.params import with_slots


def _window(params, y0, dt, t_span):
    """Integrate stage 2 with the thrust on from y0 for t_span; also return every
    step's Aux so the test can check that no contact switches."""
    sw = Switches(jnp.array(False), jnp.array(True), jnp.array(False))
    n = int(round(t_span / dt))

    @jax.jit
    def run(y0, dt):
        def body(y, k):
            y, aux = integrate.rk4_step(vector_field_aux, k * dt, y, dt, (params, sw))
            return y, aux

        return jax.lax.scan(body, y0, jnp.arange(n))

    return run(y0, dt)


@pytest.mark.slow
def test_rk4_fourth_order_on_a_window_without_switching():
    params = make_params('sim.contact="hard"', "sim.duration=0.6")
    tr = integrate.simulate(params).trajectory
    i = int(np.argmax(np.asarray(tr.stage) == 2))
    # 2 ms after the lock release: the nose, flush with the exit before, is then out,
    # so its exposure (a switch in hard mode) lies before the window.
    y0 = tr.y[i + 2]
    t_span, dts = 0.005, [5e-4, 2.5e-4, 1.25e-4]
    ref, aux = _window(params, y0, dts[-1] / 16, t_span)
    # The window must not switch: every slot keeps its side of each step.
    s = params.sub
    for d, xi in ((aux.delta_left, aux.xi_left), (aux.delta_right, aux.xi_right)):
        real = np.arange(params.gaskets.max_count) < int(params.gaskets.count)
        assert np.all(np.asarray(d)[:, real] > 0)
        inside = (np.asarray(xi) > -s.tail_length) & (np.asarray(xi) < s.head_length)
        assert np.all(inside == inside[0])
    sw = Switches(jnp.array(False), jnp.array(True), jnp.array(False))

    @jax.jit
    def end_state(y0, dt, n):  # one program for every step size (n is traced)
        def body(k, y):
            return integrate.rk4_step(vector_field_aux, k * dt, y, dt, (params, sw))[0]

        return jax.lax.fori_loop(0, n, body, y0)

    errors = [
        float(jnp.max(jnp.abs(end_state(y0, dt, int(round(t_span / dt))) - ref))) for dt in dts
    ]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.5) & (orders < 4.5)), (errors, orders)


@pytest.mark.slow
def test_smooth_mode_converges_to_hard_mode():
    hard = integrate.simulate(make_params('sim.contact="hard"')).metrics
    n = 20
    vib = ("vibration_left", "vibration_right")
    ref = np.concatenate(
        [
            hard.max_comp_left[:n],
            hard.max_comp_right[:n],
            [hard.pitch_sub],
            [getattr(hard, v) for v in vib],
        ]
    )
    diffs = []
    for k in range(4):
        p = make_params(
            'sim.contact="smooth"',
            f"sim.eps_compression={1e-5 / 10**k}",
            f"sim.eps_station={5e-3 / 10**k}",
        )
        m = integrate.simulate(p).metrics
        got = np.concatenate(
            [m.max_comp_left[:n], m.max_comp_right[:n], [m.pitch_sub], [getattr(m, v) for v in vib]]
        )
        diffs.append(np.max(np.abs(got - ref) / ref))
    assert all(b < a for a, b in zip(diffs, diffs[1:])), diffs
    assert diffs[-1] < 0.01, diffs


def test_new_values_of_the_same_shapes_do_not_recompile():
    base = make_params("sim.duration=0.6")
    integrate.simulate(base)
    before = integrate.compiled_programs()
    for k in (2.5e5, 1e6):
        g = base.gaskets.replace(stiffness=k, count=12.0, spacing=0.2)
        integrate.simulate(base.replace(gaskets=g, env=base.env.replace(rho=1000.0)))
    assert integrate.compiled_programs() == before


def test_same_config_gives_bit_identical_results():
    p = make_params("sim.duration=0.6")
    a = integrate.simulate(p)
    b = integrate.simulate(p)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_saved_samples_span_the_run():
    p = make_params("sim.duration=0.6")
    tr = integrate.simulate(p).trajectory
    assert tr.t.shape == (6000 // 10 + 1,)
    np.testing.assert_allclose(np.asarray(tr.t)[[0, -1]], [0.0, 0.6], atol=1e-12)
    assert set(np.unique(np.asarray(tr.stage))) == {1, 2}


@pytest.mark.slow
def test_simulate_in_segments_is_the_whole_rollout_with_or_without_a_bar():
    p = make_params("sim.duration=0.65")  # 650 blocks: calls of integrate.SEGMENT = 500 and 150
    whole = integrate.compiled_rollout(p, tuple(jnp.asarray(v) for v in mx.DEFAULT_TEMPERATURE))
    plain = integrate.simulate(p)
    before = integrate.compiled_programs()
    shown = integrate.simulate(p, progress=True)
    assert integrate.compiled_programs() == before  # the bar adds no program
    assert_same_program_results(whole, plain)  # one scan against segments: two programs
    for x, y in zip(jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(shown)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # the same programs


def test_another_run_length_reuses_simulates_programs_and_ends_where_it_should():
    """The run length is data: 0.6 s (600 blocks, calls of 500 and 100) and 0.627 s
    (627 blocks, the last call 127) share the programs, and the shorter run is the
    longer one's start to rounding (its last sample comes from the final-sample
    program, the longer run's from the segment's: two programs)."""
    short = make_params("sim.duration=0.6")
    integrate.simulate(short)
    before = integrate.compiled_programs()
    a = integrate.simulate(short).trajectory
    b = integrate.simulate(short.replace(sim=short.sim.replace(n_steps=6270))).trajectory
    assert integrate.compiled_programs() == before
    assert a.t.shape == (601,) and b.t.shape == (628,)
    assert_same_program_results(a, type(b)(*(np.asarray(y)[:601] for y in b)))


@pytest.mark.slow
def test_a_branching_step_gives_the_select_forms_results(short_params):
    """``simulate`` runs only each step's own stage (``branch``); the select form,
    which batches run, computes both and selects. On the short smooth case, whose
    run holds all three stages, both agree to 1e-12 of each state's range (hard
    contact: test_batch compares a vmapped batch with ``simulate`` to 1e-12)."""
    p = short_params
    tau = tuple(jnp.asarray(v) for v in mx.DEFAULT_TEMPERATURE)
    sel = jax.jit(lambda q: integrate.rollout(q, temperature=tau))(p)
    br = integrate.simulate(p)
    assert int(br.trajectory.stage[0]) == 1 and int(br.trajectory.stage[-1]) == 3
    y_sel, y_br = np.asarray(sel.trajectory.y), np.asarray(br.trajectory.y)
    scale = np.maximum(np.ptp(y_sel, axis=0), 1e-3 * np.max(np.abs(y_sel), axis=0)) + 1e-300
    assert np.max(np.abs(y_sel - y_br) / scale) < 1e-12
    for a, b in zip(jax.tree_util.tree_leaves(sel.metrics), jax.tree_util.tree_leaves(br.metrics)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_the_rk4_stage_loop_gives_the_unrolled_steps_results():
    """``rollout(unroll=False)`` runs each step's four RK4 stages as one loop (one
    vector field in the program): the same arithmetic as the unrolled step, so every
    saved state and metric agrees to 1e-12 (another compiled program), and its
    program holds the vector field once where the unrolled one holds it four times."""
    p = make_params('sim.contact="hard"', "sim.duration=1.2")
    loop = jax.jit(lambda q: integrate.rollout(q, unroll=False))(p)
    unrolled = jax.jit(lambda q: integrate.rollout(q, unroll=True))(p)
    assert int(loop.trajectory.stage[-1]) == 3
    assert_same_program_results(unrolled.trajectory, loop.trajectory)
    assert_same_program_results(unrolled.metrics, loop.metrics)

    def fields(unroll):
        j = jax.make_jaxpr(lambda q: integrate.rollout(q, unroll=unroll).metrics.peak_load)(p)
        return str(j).count("name=vector_field_aux")

    assert (fields(False), fields(True)) == (1, 4)


@pytest.mark.slow
def test_forward_mode_loops_over_the_rk4_stages_and_reverse_mode_writes_them_out():
    """``unroll=None`` ("auto"): one vector field in the program under forward mode
    (jvp, jacfwd, also vmapped), the four stages written out for a plain run (jit,
    vmap) and under reverse mode (grad, also of a vmap)."""
    p = make_params('sim.contact="smooth"', "sim.duration=0.6")
    k = p.gaskets.stiffness

    def load(k, unroll=None):
        q = p.replace(gaskets=p.gaskets.replace(stiffness=k))
        return integrate.rollout(q, unroll=unroll).metrics.peak_load

    def fields(fn, *args):
        return str(jax.make_jaxpr(fn)(*args)).count("name=vector_field_aux")

    ks = jnp.stack([k, 2 * k])
    assert fields(load, k) == fields(jax.vmap(load), ks) == 4
    assert fields(lambda k: jax.jvp(load, (k,), (k,))[1], k) == fields(jax.jacfwd(load), k) == 1
    assert fields(jax.vmap(jax.jacfwd(load)), ks) == 1
    unrolled = fields(jax.grad(lambda k: load(k, True)), k)
    assert unrolled > fields(jax.grad(lambda k: load(k, False)), k)
    assert fields(jax.grad(load), k) == unrolled
    assert fields(jax.grad(lambda k: jnp.sum(jax.vmap(load)(jnp.stack([k, 2 * k])))), k) == unrolled
    assert not stepform.forward_differentiated((p, None))


def test_forward_mode_is_told_apart_from_reverse_mode_in_nested_derivatives():
    """``stepform.forward_differentiated`` sees a forward-mode tangent wherever one
    reaches the value, through vmaps and around reverse mode; pure reverse mode has
    none."""
    seen = []

    def f(x):
        seen.append(stepform.forward_differentiated(x))
        return jnp.sum(jnp.sin(x) ** 2)

    x = jnp.ones(2)
    cases = {
        "plain": lambda: f(x),
        "grad": lambda: jax.grad(f)(x),
        "jacrev": lambda: jax.jacrev(f)(x),
        "linearize": lambda: jax.linearize(f, x),
        "vmap(grad)": lambda: jax.vmap(jax.grad(f))(jnp.ones((3, 2))),
        "jacfwd": lambda: jax.jacfwd(f)(x),
        "vmap(jacfwd)": lambda: jax.vmap(jax.jacfwd(f))(jnp.ones((3, 2))),
        "hessian": lambda: jax.hessian(f)(x),
        "jvp(grad)": lambda: jax.jvp(jax.grad(f), (x,), (x,)),
    }
    got = {}
    for name, run in cases.items():
        seen.clear()
        run()
        got[name] = seen[0]
    assert got == {
        "plain": False,
        "grad": False,
        "jacrev": False,
        "linearize": False,
        "vmap(grad)": False,
        "jacfwd": True,
        "vmap(jacfwd)": True,
        "hessian": True,
        "jvp(grad)": True,
    }


@pytest.mark.slow
def test_exact_slots_give_the_padded_layouts_results():
    """An integer count builds the program for exactly its gaskets (20 slots by
    default, not the 40 every layout was padded to before): on the default case
    and a stiffer, more preloaded one with all three stages, in both contact
    modes, every state stays within 1e-12 of its range of the padded run's and
    every metric within 1e-12 (the per-slot ones on the real slots)."""
    cases = [
        make_params("sim.duration=0.6"),
        make_params(*SHORT, "gaskets.stiffness=1e6", "gaskets.preload=1e-3"),
    ]
    for base in cases:
        for mode in ("smooth", "hard"):
            p = base.replace(sim=base.sim.replace(contact=mode))
            assert p.gaskets.max_count == int(p.gaskets.count) == 20
            exact, padded = integrate.simulate(p), integrate.simulate(with_slots(p, 40))
            y_e, y_p = np.asarray(exact.trajectory.y), np.asarray(padded.trajectory.y)
            scale = np.maximum(np.ptp(y_p, axis=0), 1e-3 * np.max(np.abs(y_p), axis=0)) + 1e-300
            assert np.max(np.abs(y_e - y_p) / scale) < 1e-12, (mode, base.gaskets.stiffness)
            assert exact.trajectory.compression_left.shape[1] == 20
            for a, b in zip(exact.metrics, padded.metrics):
                a, b = np.asarray(a), np.asarray(b)
                b = b[..., :20] if b.ndim and b.shape[-1] == 40 else b
                big = np.max(np.abs(b), initial=0.0, where=np.isfinite(b))
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * big)
