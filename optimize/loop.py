"""The optimisation loop: a hard-mode screen, then optax Adam at fixed integer
counts, then a hard-mode finish; checkpointed.

``screen`` evaluates the config's own design, every integer count on the
full-spread face and a Latin hypercube of integer-count designs in hard mode,
and starts each weight from its best valid one. The count stays at that
integer: one jitted step evaluates J (smooth contact, exact 0/1 slots) and its
forward-mode gradient in (k_e, Δl) and applies the Adam update; with a batch of
weights (the Pareto front) the same step is vmapped, so K optimisations run as
one program. ``candidates`` and ``polish`` finish in hard mode, so the design
reported is always a hard-mode evaluation of an integer design.

Size (about 450 lines): the screen, the step, the candidates, the polish and the
verification are one pipeline over one ``Setup``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from optimize import design as dz
from optimize import objective as ob
from optimize.constraints import TOLERANCE, DesignTable
from sepjax import batch
from sepjax import metrics as mx
from sepjax.keys import check

HISTORY_COLUMNS = ("step", "objective", "pitch_term", "load_term", "stiffness", "count", "spacing")


class Setup(NamedTuple):
    """Everything fixed for one optimisation."""

    base: object  # Params: the config's own design, trim solved
    smooth: object  # smooth contact, exact slots (gradients), the search's run length
    hard: object  # hard contact, integer counts, the full run (final designs)
    bounds: dz.Bounds
    obj_smooth: ob.Objective  # weight batched as (K,) for a Pareto front
    obj_hard: ob.Objective
    search: object  # hard contact, the search's run length (screen, finish, polish)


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


def prepare(
    base,
    weights,
    *,
    temperature=ob.DEFAULT_TEMPERATURE,
    refs=None,
    table: DesignTable | None = None,
):
    """Baselines of both modes for ``base`` (one per call; weights only rescale J).

    ``refs`` = (P₀ smooth, F₀ smooth, P₀ hard, F₀ hard, τ_P, τ_F, search steps)
    skips the baseline rollouts (used on resume so the objective is bit-identical).
    ``table``: the config's ``[design]`` table: its limits enter J as penalties and
    decide which hard-mode designs are valid; its count and stiffness bounds and
    least gap narrow the search box.
    """
    table = table or DesignTable({})
    base = dz.padded(base)
    hard = ob.with_mode(base, "hard")
    smooth = ob.with_mode(base, "smooth", relaxed_count=False)
    if refs is None:
        s = ob.baseline(base, 0.5, temperature=temperature, contact="smooth", relaxed_count=False)
        h = ob.baseline(base, 0.5, temperature=temperature, contact="hard", relaxed_count=False)
        exit_time = float(ob.evaluate(dz.of_params(base), hard, h).metrics.exit_time)
        refs = (
            s.pitch_ref,
            s.load_ref,
            h.pitch_ref,
            h.load_ref,
            s.tau_pitch,
            s.tau_load,
            search_steps(base, exit_time),
        )
    w = jnp.asarray(weights, jnp.float64)
    ones = jnp.ones_like(w)
    ps, fs, ph, fh, tp, tf = (float(r) for r in refs[:6])
    n = int(refs[6])

    def obj(p, f):
        values = np.tile(ob.limit_row(table.limits), (w.size, 1))  # (K, L)
        return ob.Objective(w, p * ones, f * ones, tp * ones, tf * ones, values)

    def cut(p):
        return p.replace(sim=p.sim.replace(n_steps=n))

    return Setup(
        base, cut(smooth), hard, bounds_for(base, table), obj(ps, fs), obj(ph, fh), cut(hard)
    ), refs


def bounds_for(base, table: DesignTable) -> dz.Bounds:
    """The search box for ``base`` narrowed by ``table``'s count, stiffness and least gap."""
    kw = {}
    if table.stiffness is not None:
        kw["stiffness_min"], kw["stiffness_max"] = table.stiffness
    if table.min_gap_m is not None:
        kw["spacing_min"] = table.min_gap_m
    wide = dz.Bounds.for_params(base, **kw)
    if table.count is None:
        return wide
    lo, hi = (table.count, table.count) if isinstance(table.count, int) else table.count
    check(
        "design.count",
        table.count,
        wide.count_min <= lo and hi <= wide.count_max,
        f"within [{wide.count_min:g}, {wide.count_max:g}], the counts whose least gap fits "
        f"the tube and the optimiser's slots",
    )
    return wide.replace(count_min=float(lo), count_max=float(hi))


ADAM = optax.scale_by_adam()

# Adam steps by default. From the screen's best on the default case at w = 0.5
# the smooth J falls from 0.597 to 0.442 in 8 steps at lr 0.1, then creeps
# (0.4398 at step 20, 0.4392 at step 29); the hard-mode polish finishes.
STEPS = 20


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


def _one(z, count, state, lr, params, obj, bounds):
    t, g = ob.value_and_grad_z(z, count, bounds, params, obj)
    # A non-finite evaluation is a status, not a crash: the design and Adam's
    # moments and count stay as they were (a zeroed gradient would still let the
    # momentum move the design).
    ok = jnp.isfinite(t.objective) & jnp.all(jnp.isfinite(g))
    upd, new_state = ADAM.update(jnp.where(ok, g, 0.0), state, z)
    new_state = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new_state, state)
    return jnp.where(ok, z - lr * upd, z), new_state, t


_step_many = jax.jit(jax.vmap(_one, in_axes=(0, 0, 0, None, None, 0, None)))
_step_one = jax.jit(_one)


def step(z, count, state, lr, params, obj, bounds):
    """(z (K, 2), count (K,), Adam state, lr, params, obj (K,), bounds) → (z', state',
    Terms at z), every weight in one program, the weights split over the devices
    (``sepjax.batch.spread``). K = 1 runs the unbatched program: on the default case
    it compiles in 8.8 s, the same step vmapped over one weight in 12.6 s."""
    if np.shape(z)[0] > 1:
        return batch.spread(
            _step_many,
            (z, count, state, lr, params, obj, bounds),
            (True, True, True, False, False, True, False),
        )
    first = functools.partial(jax.tree_util.tree_map, lambda a: a[0])
    out = _step_one(*first((z, count, state)), lr, params, first(obj), bounds)
    return jax.tree_util.tree_map(lambda a: a[None], out)


def compiled_steps() -> int:
    """How many programs the step's jitted functions hold in this process: JAX's own
    count of their compiled signatures (for recompilation tests)."""
    return _step_many._cache_size() + _step_one._cache_size()


@dataclasses.dataclass
class State:
    """What a checkpoint holds; z is (K, 2) (K = 1 without a Pareto front)."""

    step: int
    z: np.ndarray
    count: np.ndarray  # (K,) the integer count each weight is refined at
    opt_state: object
    best_z: np.ndarray
    best_objective: np.ndarray  # (K,) smooth J of best_z
    history: list  # rows: (k, step, objective, pitch_term, load_term, stiffness, count, spacing)
    start: np.ndarray  # (K, 3) the designs Adam started from (k_e, n, Δl): screened or the config's


# Interior designs the global phase screens by default, beside the config's own
# and one per integer count on the full-spread face: 64 designs on the default
# bounds, about 2 s on the shortened test case and 9 s on the default case, compile
# included; the finish's compiled block serves them, so no program is added.
SCREEN = 24

# Keep a start this far inside the box (in σ units), so the sigmoid map's
# gradient does not vanish for a screened design on a bound.
_INSIDE = 0.02


def own_design(setup: Setup) -> np.ndarray:
    """The config's own design, (1, 3): (k_e, n, Δl)."""
    g = setup.base.gaskets
    return np.array([[float(g.stiffness), float(g.count), float(g.spacing)]])


def initial_state(setup: Setup, start: np.ndarray | None = None) -> State:
    """Adam at the config's own design, or at ``start`` (K, 3) integer-count designs
    (from ``screen``), each weight's count held at its start's."""
    k = int(np.size(setup.obj_smooth.weight))
    if start is None:
        start = np.tile(own_design(setup), (k, 1))
    start = np.asarray(start, np.float64)
    z = np.stack(
        [np.asarray(dz.to_unconstrained(dz.Design(*row), setup.bounds, _INSIDE)) for row in start]
    )
    state = jax.vmap(ADAM.init)(jnp.asarray(z))
    return State(0, z, start[:, 1].copy(), state, z.copy(), np.full(k, np.inf), [], start)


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
    span = max(b.count_max - b.count_min, 1.0)  # a fixed count (min = max) spans nothing
    face = np.column_stack([k_face, (counts - b.count_min) / span, np.ones(len(counts))])
    u = np.concatenate([face, qmc.LatinHypercube(d=3, seed=seed).random(n)])
    k = np.exp(np.log(b.stiffness_min) + u[:, 0] * np.log(b.stiffness_max / b.stiffness_min))
    c = np.round(b.count_min + u[:, 1] * (b.count_max - b.count_min))
    sp = b.spacing_min + u[:, 2] * (b.spacing_max(c) - b.spacing_min)
    return np.stack([k, c, sp], axis=1)


def screen(setup: Setup, n: int, seed: int = 0):
    """The global phase: the config's own design and ``n`` screened designs in
    hard mode (``hard_terms`` blocks, the program the finish uses too), J
    formed per weight. Returns (best valid design per weight (K, 3), its hard J (K,))."""
    designs = np.concatenate([own_design(setup), screen_designs(setup.bounds, n, seed)])
    w = np.asarray(setup.obj_hard.weight)
    k = w.size
    block = k * N_CANDIDATES
    pad = -len(designs) % block
    padded = np.concatenate([designs, np.repeat(designs[-1:], pad, 0)])
    pitch, load, pen, status, worst = [], [], [], [], []
    for lo in range(0, len(padded), block):
        part = padded[lo : lo + block].reshape(k, N_CANDIDATES, 3)
        t = hard_terms(*(jnp.asarray(part[..., i]) for i in range(3)), setup.search, setup.obj_hard)
        pitch.append(np.asarray(t.pitch_term).ravel())
        load.append(np.asarray(t.load_term).ravel())
        pen.append(np.asarray(t.penalty).ravel())
        status.append(mx.status(t.metrics).ravel())
        worst.append(np.asarray(t.violation).ravel())
    m = len(designs)
    pitch, load, pen, status, worst = (
        np.concatenate(a)[:m] for a in (pitch, load, pen, status, worst)
    )
    j = ob.combine(w[:, None], pitch, load, pen)  # (K, m): the weights' J of every design
    pick = choose(j, np.broadcast_to(status, j.shape), np.broadcast_to(worst, j.shape))
    return designs[pick], j[np.arange(k), pick]


def designs_of(z, count, bounds: dz.Bounds) -> np.ndarray:
    """(K, 3) designs (k_e, n, Δl) of unconstrained z (K, 2) at counts (K,)."""
    d = jax.vmap(dz.from_unconstrained, in_axes=(0, 0, None))(
        jnp.asarray(z), jnp.asarray(count), bounds
    )
    return np.stack([np.asarray(d.stiffness), np.asarray(d.count), np.asarray(d.spacing)], axis=1)


def advance(state: State, setup: Setup, lr: float, steps: int) -> State:
    """One optimiser step for every weight; records the evaluated designs."""
    rate = learning_rate(state.step, lr, steps)
    z_new, opt_state, t = step(
        jnp.asarray(state.z),
        jnp.asarray(state.count),
        state.opt_state,
        rate,
        setup.smooth,
        setup.obj_smooth,
        setup.bounds,
    )
    d = designs_of(state.z, state.count, setup.bounds)
    j, p, lo = (np.asarray(a) for a in (t.objective, t.pitch_term, t.load_term))
    for i in range(len(j)):
        state.history.append((i, state.step, j[i], p[i], lo[i], *d[i]))
    better = np.isfinite(j) & (j < state.best_objective)
    best_z = np.where(better[:, None], state.z, state.best_z)
    best_j = np.where(better, j, state.best_objective)
    return dataclasses.replace(
        state,
        step=state.step + 1,
        z=np.asarray(z_new),
        opt_state=opt_state,
        best_z=best_z,
        best_objective=best_j,
    )


@jax.jit
def _hard_terms(k, n, s, params, obj):
    return jax.vmap(lambda a, b, c, o: ob.terms(dz.Design(a, b, c), params, o))(k, n, s, obj)


def hard_terms(k, n, s, params, obj):
    """Hard-mode Terms (numpy, (K, C) leading axes) of a (K, C) block of designs; obj
    batched over K. The K·C designs run as one vmapped batch split over the devices
    (``sepjax.batch.spread``)."""
    shape = np.shape(k)
    flat = [np.asarray(a, np.float64).reshape(-1) for a in (k, n, s)]
    per_design = jax.tree_util.tree_map(lambda v: np.repeat(np.asarray(v), shape[1], axis=0), obj)
    t = batch.spread(_hard_terms, (*flat, params, per_design), (True, True, True, False, True))
    return jax.tree_util.tree_map(lambda a: np.asarray(a).reshape(*shape, *np.shape(a)[1:]), t)


def choose(objective, status, violation=None):
    """Per row of (K, C) candidates, the index of the least finite J among the
    valid ones (status ``metrics.OK`` and, where ``violation`` (K, C) is given,
    every [design] limit met); a row without a valid candidate falls back to its
    least finite J (its status or its constraints then say why it failed)."""
    j = np.where(np.isfinite(objective), objective, np.inf)
    valid = status == mx.OK
    if violation is not None:
        valid = valid & (np.asarray(violation) <= TOLERANCE)
    j = np.where(valid.any(axis=1, keepdims=True), np.where(valid, j, np.inf), j)
    return np.argmin(j, axis=1)


# Hard-mode candidates per weight in ``candidates``: Adam's best and last design,
# its start, and the best design's neighbouring counts n ± 1 (same k_e, Δl
# clipped to fit), which checks the screen's count locally.
N_CANDIDATES = 5


def candidates(state: State, setup: Setup):
    """Finish the gradient phase: evaluate each weight's candidates in hard mode
    and keep the best valid one (no strike).

    Returns (designs (K, 3) numpy, hard Terms of the winners, the hard J of
    every candidate (K, N_CANDIDATES): best, last, start, n + 1, n − 1).
    """
    b = setup.bounds
    best = designs_of(state.best_z, state.count, b)
    last = designs_of(state.z, state.count, b)
    up, down = neighbour_counts(best, b)
    c = np.stack([best, last, np.asarray(state.start), up, down], axis=1)  # (K, 5, 3)
    assert c.shape[1] == N_CANDIDATES
    return pick_best(setup, c)


def neighbour_counts(designs, b: dz.Bounds):
    """The designs (K, 3) with n + 1 and with n − 1 (clipped to the bounds), same k_e,
    Δl clipped to fit the new count."""
    designs = np.atleast_2d(np.asarray(designs, np.float64))
    up, down = designs.copy(), designs.copy()
    up[:, 1] = np.minimum(designs[:, 1] + 1, b.count_max)
    down[:, 1] = np.maximum(designs[:, 1] - 1, b.count_min)
    for d in (up, down):
        d[:, 2] = np.minimum(d[:, 2], b.spacing_max(d[:, 1]))
    return up, down


def pick_best(setup: Setup, c):
    """The best valid design of each row of ``c`` (K, N_CANDIDATES, 3) in hard mode
    on the search's run length: (designs (K, 3), hard Terms of the winners, every
    candidate's hard J (K, N_CANDIDATES))."""
    t = hard_terms(*(jnp.asarray(c[..., i]) for i in range(3)), setup.search, setup.obj_hard)
    j = np.asarray(t.objective)
    pick = choose(j, mx.status(t.metrics), t.violation)
    rows = np.arange(len(c))
    return c[rows, pick], jax.tree_util.tree_map(lambda a: np.asarray(a)[rows, pick], t), j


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
        designs, winners, _ = pick_best(setup, np.stack([ks, ns, ss], axis=2))
    return designs, winners


def verify(setup: Setup, designs):
    """Hard-mode Terms of the final designs (K, 3) on the full run (the search ran
    shortened), one by one in the program the hard baseline compiled."""
    o = setup.obj_hard
    rows = []
    for i, d in enumerate(np.asarray(designs, np.float64)):
        obj = ob.Objective(
            *(
                float(np.asarray(v)[i])
                for v in (o.weight, o.pitch_ref, o.load_ref, o.tau_pitch, o.tau_load)
            ),
            np.asarray(o.limit_values)[i],
        )
        rows.append(ob.evaluate(dz.Design(*(np.asarray(v) for v in d)), setup.hard, obj))
    return jax.tree_util.tree_map(lambda *a: np.stack([np.asarray(v) for v in a]), *rows)
