"""Fixed-step RK4 rollout in ``lax.scan`` (MODEL.md §7).

``rollout(params)`` is a pure function of the parameter pytree: jit it, vmap
it or differentiate it. ``simulate`` is the jit boundary of one run (with an
optional progress bar); batches are compiled in ``batch``, gradients in
``objective`` and the optimiser, the trim solve in ``trim``;
``compiled_rollout`` is simulate's rollout jitted whole, for benchmarks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import geometry as geo
from sepjax import kinematics as kin
from sepjax import metrics as mx
from sepjax.dynamics import Switches, contact, free_field, locked_field, vector_field_aux
from sepjax.stepform import Form, default_unroll

if TYPE_CHECKING:
    from sepjax.params import Params


class Trajectory(NamedTuple):
    """Saved samples, S = n_steps / save_every + 1 of them (t = 0 … duration)."""

    t: jnp.ndarray  # (S,) [s]
    y: jnp.ndarray  # (S, 12): q then q̇
    stage: jnp.ndarray  # (S,) 1, 2 or 3
    compression_left: jnp.ndarray  # (S, N_max) active compression [m]
    compression_right: jnp.ndarray
    force_left: jnp.ndarray  # (S,) F_L [N]
    force_right: jnp.ndarray


class Result(NamedTuple):
    trajectory: Trajectory
    metrics: mx.Metrics
    final_state: jnp.ndarray  # (12,)

    @property
    def ok(self):
        """True where the rollout stayed finite (a status flag, batched like the rest)."""
        return jnp.isnan(self.metrics.nonfinite_time)


# Classical RK4: stage i evaluates f at (t + c_i dt, y + c_i dt k_{i-1}) and weighs
# its slope by b_i / 6.
_RK4_C = (0.0, 0.5, 0.5, 1.0)
_RK4_B = (1.0, 2.0, 2.0, 1.0)


def rk4_step(f, t, y, dt, args, *, unroll: bool = True):
    """One classical RK4 step of ``f(t, y, args) -> (ẏ, aux)``: (y_next, the first
    stage's aux).

    ``unroll=False`` runs the four stages as one ``lax.scan`` over the tableau, so
    the compiled program holds one copy of ``f`` instead of four (the vector field
    is most of a step, and XLA's compile time grows with the program); the runs
    are slower (benchmarks/RESULTS.md). Both do the same arithmetic in the same
    order (stage 1 adds 0 · dt · 0 to y; the slopes sum as k1 + 2k2 + 2k3 + k4).
    """
    if unroll:
        k1, aux = f(t, y, args)
        return _rk4(lambda t, y, a: f(t, y, a)[0], t, y, dt, args, k1), aux
    coef = (jnp.asarray(_RK4_C, y.dtype), jnp.asarray(_RK4_B, y.dtype))

    def stage(state, cb):
        total, k = state
        c, b = cb
        k, aux = f(t + c * dt, y + c * dt * k, args)
        return (total + b * k, k), aux

    zero = jnp.zeros_like(y)
    (total, _), aux = jax.lax.scan(stage, (zero, zero), coef)
    return y + dt / 6.0 * total, jax.tree_util.tree_map(lambda a: a[0], aux)


def _rk4(f, t, y, dt, args, k1):
    """One classical RK4 step from ``k1 = f(t, y, args)``, given, stages unrolled."""
    k2 = f(t + 0.5 * dt, y + 0.5 * dt * k1, args)
    k3 = f(t + 0.5 * dt, y + 0.5 * dt * k2, args)
    k4 = f(t + dt, y + dt * k3, args)
    return y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def initial_state(params: Params):
    """y0: trimmed stage-1 state with the sub-vehicle locked (x_s = l_s1), (12,)."""
    u = params.uuv
    heading = u.pitch - u.alpha
    z = jnp.zeros(())
    q0 = kin.Pose(z, z, z + u.pitch, z + params.sub.tail_length, z, z)
    qd0 = kin.Rates(u.speed * jnp.cos(heading), u.speed * jnp.sin(heading), z, z, z, z)
    return kin.state(q0, qd0)


def launch_steps(params: Params):
    """Step indices where the lock releases and the thrust ends (§7)."""
    dt = params.sim.dt
    k0 = jnp.round(params.launch.time / dt)
    k1 = jnp.round((params.launch.time + params.launch.push) / dt)
    return k0, k1


def switches_at(k, y, latched, params: Params) -> Switches:
    """Switches for the step that starts at index k in state y. A piecewise thrust
    holds its value at the step's midpoint through the step (exact impulse where the
    knots fall on steps; MODEL.md §4.4)."""
    k0, k1 = launch_steps(params)
    locked = k < k0
    thrust = (k >= k0) & (k < k1)
    p = kin.pose(y)
    tail = geo.tail_station(p.x_s, p.eta2, params)
    latched = latched | (~locked & (tail >= params.tube.length))
    if params.launch.profile == "constant":
        return Switches(locked, thrust, latched)
    force = params.launch.thrust_at((k - k0 + 0.5) * params.sim.dt)
    return Switches(locked, thrust, latched, force)


# Each vector field as one traced function: an RK4 step calls it four times (the
# sample once more), and jit's trace cache then traces it once per program (XLA
# inlines the calls, so the compiled step is the same). ``_field`` computes both
# stages and selects; ``_locked``, ``_free`` and ``_contact`` serve a branching
# step.
_field = jax.jit(vector_field_aux)
_free = jax.jit(free_field)
_locked = jax.jit(locked_field)
_contact = jax.jit(contact)


class Carry(NamedTuple):
    k: jnp.ndarray
    y: jnp.ndarray
    latched: jnp.ndarray
    acc: mx.Acc


def _slope(field):
    return lambda t, y, args: (field(t, y, args), ())


def _step(carry: Carry, params: Params, temperature, form: Form):
    dt = params.sim.dt
    t = carry.k * dt
    sw = switches_at(carry.k, carry.y, carry.latched, params)
    args = (params, sw)
    if form.branch:
        # Only the step's own stage: a locked step integrates the composite body
        # alone, a free one skips it. Where the predicate is batched (a vmap over
        # parameter sets, as in ``batch``) the cond computes both branches, and
        # measured 4–13 % slower there than the select form.
        inter = _contact(carry.y, args)  # the metrics' Aux and the first stage's loads

        def locked(y):
            if form.unroll:
                return _rk4(_locked, t, y, dt, args, _locked(t, y, args))
            return rk4_step(_slope(_locked), t, y, dt, args)[0]

        def free(y):
            if form.unroll:
                return _rk4(_free, t, y, dt, args, _free(t, y, args, inter))
            return rk4_step(_slope(_free), t, y, dt, args)[0]  # its first stage: the loads again

        y_next = jax.lax.cond(sw.locked, locked, free, carry.y)
        aux = inter[3]
    else:  # both stages at every RK4 stage, selected (dynamics.vector_field_aux)
        y_next, aux = rk4_step(_field, t, carry.y, dt, args, unroll=form.unroll)
    acc = mx.update(carry.acc, t, carry.y, sw, carry.latched, aux, params, temperature)
    return Carry(carry.k + 1, y_next, sw.latched, acc)


def _sample(carry: Carry, params: Params):
    """The saved sample at ``carry``: its state with the switches and the Aux of the
    step starting there (the first RK4 stage's, evaluated once more: only its
    contact loads, which is all the Aux reads, dynamics.interaction)."""
    t = carry.k * params.sim.dt
    sw = switches_at(carry.k, carry.y, carry.latched, params)
    aux = _contact(carry.y, (params, sw))[3]
    return (
        t,
        carry.y,
        mx.stage_label(sw),
        aux.comp_left,
        aux.comp_right,
        jnp.sum(aux.force_left),
        jnp.sum(aux.force_right),
    )


def _start(params: Params, y0) -> Carry:
    carry = Carry(jnp.zeros((), jnp.int64), y0, jnp.zeros((), bool), mx.init(params, y0))
    # Strongly typed leaves, as a scan step returns them, so a carry that crosses
    # a jit boundary (``simulate``'s segments) keeps one abstract type. Every float
    # leaf also gets 0 × (the sum of every parameter): whatever parameter forward
    # mode differentiates, each leaf's tangent is then nonzero from the start, so
    # the scans' JVP finds its fixed point of nonzero tangents in one trace of the
    # body instead of one per dependency hop through the carry.
    floats = [
        a
        for a in jax.tree_util.tree_leaves(params)
        if jnp.issubdtype(jnp.result_type(a), jnp.floating)
    ]
    zero = jnp.asarray(0.0 * sum(jnp.sum(a) for a in floats))

    def typed(a):
        a = jnp.asarray(a, dtype=jnp.result_type(a))
        return a + zero.astype(a.dtype) if jnp.issubdtype(a.dtype, jnp.floating) else a

    return jax.tree_util.tree_map(typed, carry)


# Each step is rematerialised under reverse mode: a gradient stores its carry (0.8 KB
# with 20 gasket slots, 1.1 KB with 40) rather than the RK4 stages' intermediates
# (about 39 KB a step with 40 slots) and recomputes one step at a time. A
# checkpoint per block of sim.save_every steps stored fewer carries, but its
# backward pass wrote, copied and read back every block's intermediates, and the
# default case's reverse-mode gradient ran 2.7 x slower with the same stages
# (benchmarks/RESULTS.md, "Reverse mode: a checkpoint per step").
_checkpointed_step = jax.checkpoint(_step, static_argnums=(3,))


def _block(carry: Carry, params: Params, temperature, form: Form) -> Carry:
    """``sim.save_every`` steps from ``carry``: one scan, so the compiled program
    holds one copy of the RK4 step (it dominates the compile time)."""

    def one(c, _):
        return _checkpointed_step(c, params, temperature, form), None

    return jax.lax.scan(one, carry, None, params.sim.save_every)[0]


def _advance(carry: Carry, params: Params, temperature, n_chunks: int, form: Form):
    """``n_chunks`` blocks of ``sim.save_every`` steps: (carry, their n_chunks samples)."""

    def chunk(carry, _):
        return _block(carry, params, temperature, form), _sample(carry, params)

    return jax.lax.scan(chunk, carry, None, n_chunks)


def _finish(carry: Carry, samples, params: Params, temperature) -> Result:
    """The Result from the final carry and the samples before it, (n_chunks, …)."""
    last = _sample(carry, params)  # the final state, as one more sample
    samples = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b[None]]), samples, last)
    return Result(Trajectory(*samples), mx.finish(carry.acc, temperature), carry.y)


def rollout(
    params: Params,
    y0=None,
    *,
    temperature=None,
    branch: bool = False,
    unroll: bool | None = None,
) -> Result:
    """Integrate one separation; pure and traceable.

    ``y0`` defaults to ``initial_state(params)``. ``temperature`` is (τ_P [rad],
    τ_F [N]) of the smooth maxima in the metrics (default
    ``metrics.DEFAULT_TEMPERATURE``).

    Reverse-mode memory grows with ``sim.n_steps`` by one carry (about 1 KB) a
    step: each step is rematerialised (``jax.checkpoint``), so a gradient stores
    its carries rather than every RK4 stage's intermediates.

    With ``branch`` each step evaluates only its own stage's equations (a
    ``lax.cond``): ``simulate`` ran 4–25 % faster with it (benchmarks/RESULTS.md).
    Vmapped over parameter sets, the cond computes both stages anyway, and the
    default select form is the faster there. The results agree to rounding.

    ``unroll=False`` loops over each step's four RK4 stages (``rk4_step``): the
    program holds one vector field instead of four. A forward-mode derivative
    then compiles about 3 × faster and, on the commands' XLA:CPU path, runs
    1.4–1.7 × slower; a reverse-mode one runs 2.1 × slower; a plain run is up to
    4.7 × slower (benchmarks/RESULTS.md). ``unroll=None`` (``default_unroll``,
    $SEPJAX_RK4) loops where ``params`` or ``y0`` carry forward-mode tangents
    inside the traced function and writes the stages out otherwise.
    """
    unroll = default_unroll((params, y0)) if unroll is None else unroll
    y0 = initial_state(params) if y0 is None else y0
    temperature = mx.DEFAULT_TEMPERATURE if temperature is None else temperature
    carry, samples = _advance(
        _start(params, y0),
        params,
        temperature,
        params.sim.n_steps // params.sim.save_every,
        Form(branch, unroll),
    )
    return _finish(carry, samples, params, temperature)


# simulate's step: branching, its RK4 stages in a loop. A run compiles its programs
# once and runs them once, so compile time counts most: on the default case its
# first call took 5.6 s against 8.4 s unrolled, a rerun 0.353 s against 0.339 s
# (the commands' XLA path, benchmarks/RESULTS.md).
SIMULATE_FORM = Form(branch=True, unroll=False)


@jax.jit
def compiled_rollout(params: Params, temperature) -> Result:
    """``rollout`` in simulate's form (SIMULATE_FORM) jitted whole, one scan
    (``simulate`` runs the same in segments)."""
    return rollout(params, temperature=temperature, **SIMULATE_FORM._asdict())


# simulate's calls: SEGMENT saved blocks each, the last one fewer. The count of
# blocks a call advances is data, so every run length shares its programs. Each
# call costs about 0.3 ms beyond its steps: 50 blocks a call made the default
# hard rollout 1.4 × one whole scan, 500 about 1.1 × (benchmarks/RESULTS.md).
SEGMENT = 500


def _segment_blocks(carry: Carry, params: Params, temperature, n):
    """The first ``n`` (≤ SEGMENT, data) blocks from ``carry``: (carry, their
    samples in a (SEGMENT, …) buffer whose rows past ``n`` are zeros)."""
    shapes = jax.eval_shape(_sample, carry, params)
    buf = jax.tree_util.tree_map(lambda a: jnp.zeros((SEGMENT, *a.shape), a.dtype), shapes)

    def chunk(i, state):
        c, b = state
        b = jax.tree_util.tree_map(lambda a, x: a.at[i].set(x), b, _sample(c, params))
        return _block(c, params, temperature, SIMULATE_FORM), b

    return jax.lax.fori_loop(0, n, chunk, (carry, buf))


def _without_run_length(params: Params) -> Params:
    """``params`` with ``sim.n_steps`` set to 0: simulate's programs take the run
    length as data, and the step count is static (part of a program's signature)."""
    return params.replace(sim=params.sim.replace(n_steps=0))


# The jit boundary of ``simulate``: a run is one program for its first carry, one
# for a segment (called once per SEGMENT blocks), one for the last sample and one
# for the metrics, the same for every run length. The programs hold no host
# callback, so JAX's persistent cache can keep them (an executable with a
# callback is never cached).
_begin = jax.jit(lambda params: _start(params, initial_state(params)))
_segment = jax.jit(_segment_blocks)
_last = jax.jit(_sample)
_metrics = jax.jit(mx.finish)


def compiled_programs() -> int:
    """How many programs ``simulate``'s jitted functions hold in this process: JAX's
    own count of their compiled signatures (for recompilation tests; ``_cache_size``
    is not in JAX's type stubs)."""
    fns = (_begin, _segment, _last, _metrics)
    return sum(f._cache_size() for f in fns)  # pyright: ignore[reportAttributeAccessIssue]


def simulate(params: Params, *, temperature=None, progress: bool = False) -> Result:
    """Compile (once per static configuration other than the run length) and run
    ``rollout`` in SIMULATE_FORM, SEGMENT saved blocks per call; the same Result to
    rounding (other programs, 1e-12 relative).

    With ``progress`` a tqdm bar shows the steps done (and, until the first segment
    is back, that the program is being compiled); with or without it the programs
    are the same.
    """
    temperature = mx.DEFAULT_TEMPERATURE if temperature is None else temperature
    temperature = tuple(jnp.asarray(v, jnp.float64) for v in temperature)
    every = params.sim.save_every
    n_chunks = params.sim.n_steps // every
    q = _without_run_length(params)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        # The first segment carries the compile (seconds; the run is milliseconds a
        # segment), so the bar says so rather than sitting at 0 % then leaping.
        bar = tqdm(total=params.sim.n_steps, unit="step", desc="simulate", leave=False)
        bar.set_postfix_str("compiling or loading the program", refresh=True)
    try:
        carry, parts = _begin(q), []
        for lo in range(0, n_chunks, SEGMENT):
            n = min(SEGMENT, n_chunks - lo)
            carry, buf = _segment(carry, q, temperature, jnp.asarray(n, jnp.int64))
            parts.append((buf, n))
            if bar is not None:
                jax.block_until_ready(carry.k)
                bar.set_postfix_str("", refresh=False)
                bar.update(n * every)
        last = _last(carry, q)

        # The rows are joined on the host: eager jax slicing and concatenation
        # would compile small programs per run length in every new process.
        def join(*leaves):
            rows = [np.asarray(a)[:n] for a, (_, n) in zip(leaves, parts)]
            return jnp.asarray(np.concatenate([*rows, np.asarray(leaves[-1])[None]]))

        samples = jax.tree_util.tree_map(join, *(b for b, _ in parts), last)
        return Result(Trajectory(*samples), _metrics(carry.acc, temperature), carry.y)
    finally:
        if bar is not None:
            bar.close()
