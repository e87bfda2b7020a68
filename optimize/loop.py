"""The optimisation loop: a hard-mode screen, then optax Adam, checkpointed.

``screen`` evaluates a Latin hypercube of integer-count designs in hard mode
and starts each weight from its best valid one. One jitted step evaluates J
and its forward-mode gradient at the current design and applies the Adam
update; with a batch of weights (the Pareto front) the same step is vmapped,
so K optimisations run as one program. ``round_counts`` finishes in hard mode.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from optimize import design as dz
from optimize import objective as ob
from sepjax import metrics as mx

HISTORY_COLUMNS = ("step", "objective", "pitch_term", "load_term", "stiffness", "count", "spacing")


class Setup(NamedTuple):
    """Everything fixed for one optimisation."""

    base: object  # Params: the config's own design, trim solved
    smooth: object  # smooth contact, relaxed count (gradients), the search's run length
    hard: object  # hard contact, integer counts, the full run (final designs)
    bounds: dz.Bounds
    obj_smooth: ob.Objective  # weight batched as (K,) for a Pareto front
    obj_hard: ob.Objective
    search: object  # hard contact, the search's run length (screen, rounding, polish)


# J reads stage 2 only, which ends at the exit, so the search's rollouts stop
# this fraction of the baseline's exit time after it. On the default case every
# design of the dense grid exits within 0.05 % of the others; a design that
# has not exited by then is reported no_exit (infeasible), never mis-scored.
# The final designs are verified on the full run (``verify``).
SEARCH_MARGIN = 0.05


def search_steps(base, exit_time: float) -> int:
    """The search's step count: past ``exit_time`` [s] by SEARCH_MARGIN, whole saved blocks."""
    sim = base.sim
    if not np.isfinite(exit_time):
        return sim.n_steps
    n = np.ceil(exit_time * (1 + SEARCH_MARGIN) / float(sim.dt) / sim.save_every) * sim.save_every
    return int(min(n, sim.n_steps))


def prepare(base, weights, *, count_width=0.25, temperature=ob.DEFAULT_TEMPERATURE, refs=None):
    """Baselines of both modes for ``base`` (one per call; weights only rescale J).

    ``refs`` = (P₀ smooth, F₀ smooth, P₀ hard, F₀ hard, τ_P, τ_F, search steps)
    skips the baseline rollouts (used on resume so the objective is bit-identical).
    """
    base = base.replace(gaskets=base.gaskets.replace(count_width=count_width))
    hard = ob.with_mode(base, "hard")
    if refs is None:
        s = ob.baseline(base, 0.5, temperature=temperature, contact="smooth")
        h = ob.baseline(base, 0.5, temperature=temperature, contact="hard")
        exit_time = float(ob.evaluate(dz.of_params(base), hard, h).metrics.exit_time)
        refs = (s.pitch_ref, s.load_ref, h.pitch_ref, h.load_ref, s.tau_pitch, s.tau_load,
                search_steps(base, exit_time))  # fmt: skip
    if len(refs) == 6:  # a run.json from before the shortened search
        refs = (*refs, base.sim.n_steps)
    w = jnp.asarray(weights, jnp.float64)
    ones = jnp.ones_like(w)
    ps, fs, ph, fh, tp, tf = (float(r) for r in refs[:6])
    n = int(refs[6])

    def obj(p, f):
        return ob.Objective(w, p * ones, f * ones, tp * ones, tf * ones)

    def cut(p):
        return p.replace(sim=p.sim.replace(n_steps=n))

    return Setup(base, cut(ob.with_mode(base, "smooth")), hard, dz.Bounds.for_params(base),
                 obj(ps, fs), obj(ph, fh), cut(hard)), refs  # fmt: skip


ADAM = optax.scale_by_adam()


def learning_rate(step: int, lr: float, steps: int) -> float:
    """Cosine decay from ``lr`` to ``lr``/10 over ``steps`` (then held).

    Adam, because the three coordinates have unrelated scales and the
    objective is rugged (the pitch oscillation moves with the design): its
    per-coordinate normalisation makes a step mean the same in each, and the
    decay lets the last steps settle instead of bouncing between ridges. The
    rate is computed here and passed in, so one compiled step serves any run.
    """
    frac = min(step, steps) / max(steps, 1)
    return float(lr * (0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * frac))))


def _one(z, state, lr, params, obj, bounds):
    t, g = ob.value_and_grad_z(z, bounds, params, obj)
    # A non-finite evaluation is a status, not a crash: the design and Adam's
    # moments and count stay as they were (a zeroed gradient would still let the
    # momentum move the design).
    ok = jnp.isfinite(t.objective) & jnp.all(jnp.isfinite(g))
    upd, new_state = ADAM.update(jnp.where(ok, g, 0.0), state, z)
    new_state = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new_state, state)
    return jnp.where(ok, z - lr * upd, z), new_state, t


# step(z (K, 3), adam state, lr, params, obj (K,), bounds) → (z', state', Terms at z)
step = jax.jit(jax.vmap(_one, in_axes=(0, 0, None, None, 0, None)))


@dataclasses.dataclass
class State:
    """What a checkpoint holds; z is (K, 3) (K = 1 without a Pareto front)."""

    step: int
    z: np.ndarray
    opt_state: object
    best_z: np.ndarray
    best_objective: np.ndarray  # (K,) smooth J of best_z
    history: list  # rows: (k, step, objective, pitch_term, load_term, stiffness, count, spacing)
    screen: np.ndarray | None = None  # (K, 3) best screened design per weight (k_e, n, Δl)


# Interior designs the global phase screens by default, beside the config's own
# and one per integer count on the full-spread face: 64 designs on the default
# bounds, 6 s on the shortened test case and 12 s on the default case, compile
# included; the rounding's compiled block serves them, so no program is added.
SCREEN = 24

# Keep a start this far inside the box (in σ units), so the sigmoid map's
# gradient does not vanish for a screened design on a bound.
_INSIDE = 0.02


def initial_state(setup: Setup, start: np.ndarray | None = None) -> State:
    """Adam at the config's own design, or at ``start`` (K, 3) designs (from ``screen``)."""
    k = int(np.size(setup.obj_smooth.weight))
    b = setup.bounds
    if start is None:
        z0 = np.asarray(dz.to_unconstrained(dz.of_params(setup.base), b))
        z = np.tile(z0, (k, 1))
    else:
        z = np.stack([np.asarray(dz.to_unconstrained(dz.Design(*row), b)) for row in start])
        u = np.clip(1 / (1 + np.exp(-z)), _INSIDE, 1 - _INSIDE)
        z = np.log(u) - np.log1p(-u)
    state = jax.vmap(ADAM.init)(jnp.asarray(z))
    screen = None if start is None else np.asarray(start, np.float64)
    return State(0, z, state, z.copy(), np.full(k, np.inf), [], screen)


def screen_designs(bounds: dz.Bounds, n: int, seed: int = 0) -> np.ndarray:
    """Integer-count designs (m, 3) spread over the box, in (log k_e, n, Δl as a
    fraction of its range for that n):

    * every integer count on the face Δl = Δl_max(n) (the gaskets spread over the
      whole tube, the paper's layout, where the reference grids' best designs
      lie), each with a k_e from a Latin hypercube over log k_e;
    * ``n`` designs of a Latin hypercube through the whole box.
    """
    from scipy.stats import qmc

    b = bounds
    counts = np.arange(np.ceil(b.count_min), np.floor(b.count_max) + 1)
    k_face = qmc.LatinHypercube(d=1, seed=seed + 1).random(len(counts))[:, 0]
    face = np.column_stack([k_face, (counts - b.count_min) / (b.count_max - b.count_min),
                            np.ones(len(counts))])  # fmt: skip
    u = np.concatenate([face, qmc.LatinHypercube(d=3, seed=seed).random(n)])
    k = np.exp(np.log(b.stiffness_min) + u[:, 0] * np.log(b.stiffness_max / b.stiffness_min))
    c = np.round(b.count_min + u[:, 1] * (b.count_max - b.count_min))
    sp = b.spacing_min + u[:, 2] * (b.spacing_max(c) - b.spacing_min)
    return np.stack([k, c, sp], axis=1)


def screen(setup: Setup, n: int, seed: int = 0):
    """The global phase: the config's own design and ``n`` screened designs in
    hard mode (``hard_terms`` blocks, the program the rounding compiles), J
    formed per weight. Returns (best valid design per weight (K, 3), its hard J (K,))."""
    g = setup.base.gaskets
    own = np.array([[float(g.stiffness), float(g.count), float(g.spacing)]])
    designs = np.concatenate([own, screen_designs(setup.bounds, n, seed)])
    w = np.asarray(setup.obj_hard.weight)
    k = w.size
    block = k * N_CANDIDATES
    pad = -len(designs) % block
    padded = np.concatenate([designs, np.repeat(designs[-1:], pad, 0)])
    pitch, load, pen, status = [], [], [], []
    for lo in range(0, len(padded), block):
        part = padded[lo : lo + block].reshape(k, N_CANDIDATES, 3)
        t = hard_terms(*(jnp.asarray(part[..., i]) for i in range(3)), setup.search, setup.obj_hard)
        pitch.append(np.asarray(t.pitch_term).ravel())
        load.append(np.asarray(t.load_term).ravel())
        pen.append(np.asarray(t.penalty).ravel())
        status.append(mx.status(t.metrics).ravel())
    m = len(designs)
    pitch, load, pen, status = (np.concatenate(a)[:m] for a in (pitch, load, pen, status))
    j = ob.combine(w[:, None], pitch, load, pen)  # (K, m): the weights' J of every design
    pick = choose(j, np.broadcast_to(status, j.shape))
    return designs[pick], j[np.arange(k), pick]


def advance(state: State, setup: Setup, lr: float, steps: int) -> State:
    """One optimiser step for every weight; records the evaluated designs."""
    z = jnp.asarray(state.z)
    rate = learning_rate(state.step, lr, steps)
    z_new, opt_state, t = step(z, state.opt_state, rate, setup.smooth, setup.obj_smooth,
                               setup.bounds)  # fmt: skip
    d = jax.vmap(dz.from_unconstrained, in_axes=(0, None))(z, setup.bounds)
    j, p, lo = (np.asarray(a) for a in (t.objective, t.pitch_term, t.load_term))
    kk, nn, ss = (np.asarray(a) for a in (d.stiffness, d.count, d.spacing))
    for i in range(len(j)):
        state.history.append((i, state.step, j[i], p[i], lo[i], kk[i], nn[i], ss[i]))
    better = np.isfinite(j) & (j < state.best_objective)
    best_z = np.where(better[:, None], state.z, state.best_z)
    best_j = np.where(better, j, state.best_objective)
    return State(state.step + 1, np.asarray(z_new), opt_state, best_z, best_j, state.history,
                 state.screen)  # fmt: skip


def integer_candidates(setup: Setup, zs):
    """Integer neighbours ⌊n⌋, ⌈n⌉ of each design in zs (K, M, 3), Δl clipped to fit."""
    b = setup.bounds
    d = jax.vmap(jax.vmap(dz.from_unconstrained, in_axes=(0, None)), in_axes=(0, None))(zs, b)
    k, n, s = (np.asarray(a) for a in (d.stiffness, d.count, d.spacing))
    lo = np.clip(np.floor(n + 1e-9), b.count_min, b.count_max)
    hi = np.clip(np.ceil(n - 1e-9), b.count_min, b.count_max)
    ks = np.concatenate([k, k], axis=1)
    ns = np.concatenate([lo, hi], axis=1)
    ss = np.minimum(np.concatenate([s, s], axis=1), b.spacing_max(ns))
    return ks, ns, ss


@jax.jit
def hard_terms(k, n, s, params, obj):
    """Hard-mode Terms of a (K, C) block of designs; obj batched over K."""

    def row(k, n, s, obj):
        return jax.vmap(lambda a, b, c: ob.terms(dz.Design(a, b, c), params, obj))(k, n, s)

    return jax.vmap(row)(k, n, s, obj)


def choose(objective, status):
    """Per row of (K, C) candidates, the index of the least finite J among the
    valid ones (status ``metrics.OK``); a row without a valid candidate falls
    back to its least finite J (its status then says why it failed)."""
    j = np.where(np.isfinite(objective), objective, np.inf)
    valid = status == mx.OK
    j = np.where(valid.any(axis=1, keepdims=True), np.where(valid, j, np.inf), j)
    return np.argmin(j, axis=1)


# Hard-mode candidates per weight in round_counts: the best and the last design,
# each with n rounded down and up, and the config's own design.
N_CANDIDATES = 5


def round_counts(state: State, setup: Setup):
    """Finish: evaluate integer neighbours of the best and the last design, and the
    screen's best (the config's own without a screen), in hard mode; keep the best
    valid one (no strike) for each weight.

    Returns (designs (K, 3) numpy, hard Terms of the winners).
    """
    zs = np.stack([state.best_z, state.z], axis=1)
    ks, ns, ss = integer_candidates(setup, zs)
    g = setup.base.gaskets
    base = np.array([[float(g.stiffness), float(g.count), float(g.spacing)]] * len(ks))
    if state.screen is not None:
        base = np.asarray(state.screen)
    ks = np.concatenate([ks, base[:, :1]], axis=1)
    ns = np.concatenate([ns, base[:, 1:2]], axis=1)
    ss = np.concatenate([ss, base[:, 2:]], axis=1)
    assert ks.shape[1] == N_CANDIDATES
    t = hard_terms(jnp.asarray(ks), jnp.asarray(ns), jnp.asarray(ss), setup.search, setup.obj_hard)
    pick = choose(np.asarray(t.objective), mx.status(t.metrics))
    rows = np.arange(len(ks))
    designs = np.stack([ks[rows, pick], ns[rows, pick], ss[rows, pick]], axis=1)
    winners = jax.tree_util.tree_map(lambda a: np.asarray(a)[rows, pick], t)
    return designs, winners


# Compass search of ``polish``: factor on k_e and step in the spacing fraction
# of the first round; each round halves both (in log k_e and in the fraction).
POLISH_ROUNDS = 4
POLISH_K, POLISH_F = 1.5, 0.2


def polish(setup: Setup, designs, winners, rounds: int = POLISH_ROUNDS):
    """Hard-mode compass search at each weight's fixed integer count: the design
    and its four neighbours (k_e × or ÷ a factor, Δl's fraction of its range ±
    a step, clipped to the box) in one ``hard_terms`` block; keep the best
    valid, halve the steps, repeat. Returns (designs (K, 3), hard Terms)."""
    b = setup.bounds
    designs = np.array(designs, np.float64)
    for r in range(rounds):
        fk, df = POLISH_K ** (0.5**r), POLISH_F * 0.5**r
        k, n, s = designs.T
        top = b.spacing_max(n)
        frac = (s - b.spacing_min) / (top - b.spacing_min)
        ks = np.stack([k, k * fk, k / fk, k, k], axis=1).clip(b.stiffness_min, b.stiffness_max)
        fr = np.stack([frac, frac, frac, frac + df, frac - df], axis=1).clip(0.0, 1.0)
        ss = b.spacing_min + fr * (top - b.spacing_min)[:, None]
        ns = np.repeat(n[:, None], N_CANDIDATES, axis=1)
        t = hard_terms(
            jnp.asarray(ks), jnp.asarray(ns), jnp.asarray(ss), setup.search, setup.obj_hard
        )
        pick = choose(np.asarray(t.objective), mx.status(t.metrics))
        rows = np.arange(len(ks))
        designs = np.stack([ks[rows, pick], ns[rows, pick], ss[rows, pick]], axis=1)
        winners = jax.tree_util.tree_map(lambda a, r=rows, p=pick: np.asarray(a)[r, p], t)
    return designs, winners


def verify(setup: Setup, designs):
    """Hard-mode Terms of the final designs (K, 3) on the full run (the search
    ran shortened); in the (K, N_CANDIDATES) block ``paper_cases`` uses too."""
    blocks = [np.repeat(np.asarray(designs)[:, i : i + 1], N_CANDIDATES, axis=1) for i in range(3)]
    t = hard_terms(*(jnp.asarray(b) for b in blocks), setup.hard, setup.obj_hard)
    return jax.tree_util.tree_map(lambda a: np.asarray(a)[:, 0], t)
