"""Fixed-step RK4 rollout in ``lax.scan`` (MODEL.md §7).

``rollout(params)`` is a pure function of the parameter pytree: jit it, vmap
it or differentiate it. ``simulate`` is the jit boundary of one run (with an
optional progress bar); batches are compiled in ``batch``, gradients in
``objective`` and the optimiser, the trim solve in ``trim``.
"""

from __future__ import annotations

import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import geometry as geo
from sepjax import kinematics as kin
from sepjax import metrics as mx
from sepjax.dynamics import Switches, vector_field_aux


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


def rk4_step(f, t, y, dt, args):
    """One classical RK4 step; returns (y_next, aux of the first stage)."""
    k1, aux = f(t, y, args)
    k2, _ = f(t + 0.5 * dt, y + 0.5 * dt * k1, args)
    k3, _ = f(t + 0.5 * dt, y + 0.5 * dt * k2, args)
    k4, _ = f(t + dt, y + dt * k3, args)
    return y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4), aux


def initial_state(params):
    """y0: trimmed stage-1 state with the sub-vehicle locked (x_s = l_s1), (12,)."""
    u = params.uuv
    heading = u.pitch - u.alpha
    z = jnp.zeros(())
    q0 = kin.Pose(z, z, z + u.pitch, z + params.sub.tail_length, z, z)
    qd0 = kin.Rates(u.speed * jnp.cos(heading), u.speed * jnp.sin(heading), z, z, z, z)
    return kin.state(q0, qd0)


def launch_steps(params):
    """Step indices where the lock releases and the thrust ends (§7)."""
    dt = params.sim.dt
    k0 = jnp.round(params.launch.time / dt)
    k1 = jnp.round((params.launch.time + params.launch.duration) / dt)
    return k0, k1


def switches_at(k, y, latched, params) -> Switches:
    """Switches for the step that starts at index k in state y."""
    k0, k1 = launch_steps(params)
    locked = k < k0
    thrust = (k >= k0) & (k < k1)
    p = kin.pose(y)
    tail = geo.tail_station(p.x_s, p.eta2, params)
    return Switches(locked, thrust, latched | (~locked & (tail >= params.tube.length)))


class Carry(NamedTuple):
    k: jnp.ndarray
    y: jnp.ndarray
    latched: jnp.ndarray
    acc: mx.Acc


def _step(carry: Carry, params, temperature):
    dt = params.sim.dt
    t = carry.k * dt
    sw = switches_at(carry.k, carry.y, carry.latched, params)
    y_next, aux = rk4_step(vector_field_aux, t, carry.y, dt, (params, sw))
    acc = mx.update(carry.acc, t, carry.y, sw, carry.latched, aux, params, temperature)
    return Carry(carry.k + 1, y_next, sw.latched, acc)


def _sample(carry: Carry, params):
    """The saved sample at ``carry``: its state with the switches and the Aux of the
    step starting there (the first RK4 stage's, evaluated once more)."""
    t = carry.k * params.sim.dt
    sw = switches_at(carry.k, carry.y, carry.latched, params)
    _, aux = vector_field_aux(t, carry.y, (params, sw))
    return (t, carry.y, mx.stage_label(sw), aux.comp_left, aux.comp_right,
            jnp.sum(aux.force_left), jnp.sum(aux.force_right))  # fmt: skip


def rollout(params, y0=None, *, temperature=None, progress=None, progress_args=()) -> Result:
    """Integrate one separation; pure and traceable.

    ``y0`` defaults to ``initial_state(params)``. ``temperature`` is (τ_P [rad],
    τ_F [N]) of the smooth maxima in the metrics (default
    ``metrics.DEFAULT_TEMPERATURE``). ``progress`` is an optional host callback
    ``progress(*progress_args, done_steps)`` called about 25 times per run;
    ``progress_args`` are traced values passed through to it.

    Reverse-mode memory is bounded: each block of ``sim.save_every`` steps is
    rematerialised (``jax.checkpoint``), so a gradient stores one carry per
    saved sample rather than every RK4 stage of every step.
    """
    y0 = initial_state(params) if y0 is None else y0
    temperature = mx.DEFAULT_TEMPERATURE if temperature is None else temperature
    every = params.sim.save_every
    n_chunks = params.sim.n_steps // every
    tick = max(1, n_chunks // 25)
    carry = Carry(jnp.zeros((), jnp.int64), y0, jnp.zeros((), bool), mx.init(params, y0))

    @jax.checkpoint
    def block(carry, params, temperature):
        # One scan over the block's steps, so the compiled program holds one copy
        # of the RK4 step (it dominates the compile time).
        def one(c, _):
            return _step(c, params, temperature), None

        return jax.lax.scan(one, carry, None, every)[0]

    def chunk(carry, i):
        sample = _sample(carry, params)
        carry = block(carry, params, temperature)
        if progress is not None:
            jax.lax.cond(
                (i + 1) % tick == 0,
                lambda: jax.debug.callback(progress, *progress_args, (i + 1) * every),
                lambda: None,
            )
        return carry, sample

    carry, samples = jax.lax.scan(chunk, carry, jnp.arange(n_chunks))
    last = _sample(carry, params)  # the final state, as one more sample
    samples = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b[None]]), samples, last)
    return Result(Trajectory(*samples), mx.finish(carry.acc, temperature), carry.y)


@jax.jit
def compiled_rollout(params, temperature, run=0) -> Result:
    """``rollout`` compiled once per static configuration.

    The rollout reports its steps to the callback registered under the
    (traced) id ``run`` (``register_progress``); with none registered, as for
    run 0, the reports are dropped. Every run with or without a bar shares the
    one compiled program.
    """
    return rollout(params, temperature=temperature, progress=_report, progress_args=(run,))


_CALLBACKS: dict[int, object] = {}  # run id -> callback(done_steps), while the run lasts
_RUN_IDS = itertools.count(1)


def register_progress(fn) -> int:
    """Register ``fn(done_steps)`` for one run; returns the run id for ``compiled_rollout``."""
    run = next(_RUN_IDS)
    _CALLBACKS[run] = fn
    return run


def unregister_progress(run: int) -> None:
    _CALLBACKS.pop(run, None)


def _report(run, done):
    fn = _CALLBACKS.get(int(np.asarray(run)))
    if fn is not None:
        fn(int(np.asarray(done)))


def simulate(params, *, temperature=None, progress: bool = False) -> Result:
    """Compile (once per static configuration) and run ``rollout``.

    With ``progress`` a tqdm bar shows the steps done once the run has taken
    more than two seconds.
    """
    temperature = mx.DEFAULT_TEMPERATURE if temperature is None else temperature
    temperature = tuple(jnp.asarray(v, jnp.float64) for v in temperature)
    if not progress:
        return compiled_rollout(params, temperature, 0)
    from tqdm.auto import tqdm

    bar = tqdm(total=params.sim.n_steps, unit="step", delay=2.0, desc="simulate", leave=False)
    state = {"done": 0}

    def advance(done):
        if done > state["done"]:  # host callbacks may arrive out of order
            bar.update(done - state["done"])
            state["done"] = done

    run = register_progress(advance)
    try:
        result = compiled_rollout(params, temperature, run)
        jax.block_until_ready(result)
    finally:
        unregister_progress(run)
        bar.close()
    return result
