"""Graded gasket layouts by gradient (MODEL.md §8, §9): a stiffness per gasket and
per wall, and optionally free positions, at a fixed count, under the constraints
of the config's ``[design]`` table.

The design is an unconstrained vector mapped into the bounds, so every iterate
is a valid layout:

    k_i = exp(log k_lo + (log k_hi − log k_lo) σ(z_i))            (2n: left, right)
    x_1 = F s_0,  x_{i+1} = x_i + g_min + F s_i,  s = softmax(u)   (n + 1 logits)

with F = L_la − (n − 1) g_min the length left after the minimum gaps (the last
share s_n is the room above the top gasket). The smooth-contact J of MODEL.md §9
(plus an optional vibration term) and the ``[design]`` constraints, as an
augmented Lagrangian, are differentiated in reverse mode through the
checkpointed rollout; Adam steps the design. Every iterate is scored again in
hard contact, and the best hard-feasible one is kept; the result is verified
in hard contact on the full run. A design that violates a constraint there is
never returned.

Size (about 1200 lines): the graded search, the shaped launch, the catalogue
rounding, the robust conditions and the result record share one Adam loop, its
checkpoint and its hard-mode scoring; each part is a section below.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from optimize import design as dz
from optimize import robust as rb
from optimize import table as design_table
from optimize.constraints import (
    CONSTRAINTS,
    DesignTable,
    feasible,
    launch_rows,
    rows,
    violations,
)
from sepjax import geometry as geo
from sepjax import metrics as mx
from sepjax.integrate import rollout, simulate
from sepjax.keys import check
from sepjax.output.files import atomic_write
from sepjax.params import Params, impulse_of, with_contact

# The uniform optimiser's stiffness bounds [N/m] and its least spacing [m] (design.Bounds),
# the defaults where [design] sets none.
STIFFNESS = (dz.Bounds.stiffness_min, dz.Bounds.stiffness_max)
MIN_GAP = dz.Bounds.spacing_min
# The augmented Lagrangian's penalty weight on the normalised violations.
RHO = 100.0


class Layout(NamedTuple):
    """Per-gasket values of one graded layout, each (n,): left and right k [N/m], x [m];
    with a shaped launch its knots (M,): times after the release [s], forces [N]."""

    stiffness_left: jnp.ndarray
    stiffness_right: jnp.ndarray
    positions: jnp.ndarray
    knot_times: np.ndarray | None = None
    knot_forces: jnp.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class Space:
    """The map from the unconstrained design z to a Layout (``n`` gaskets).

    What ``vary`` leaves out stays as given: ``fixed_stiffness`` (left, right) and
    ``fixed_positions``. With "launch", the last M entries of z set the knot forces
    at ``knot_times`` with the impulse held: f = I p / Σ ½ (p_j + p_{j−1}) Δt_j,
    p = exp(w − max w)."""

    n: int
    tube_length: float
    stiffness: tuple[float, float]
    min_gap: float
    vary: tuple[str, ...]
    fixed_positions: tuple[float, ...]
    fixed_stiffness: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())
    knot_times: tuple[float, ...] = ()
    impulse: float = 0.0  # [N s]; with impulse_free the least one
    max_thrust: float | None = None  # [N]
    impulse_free: bool = False  # I = impulse (1 + softplus(a)), a one more variable

    @property
    def launch_size(self) -> int:
        return len(self.knot_times) + self.impulse_free if "launch" in self.vary else 0

    @property
    def size(self) -> int:
        return (
            (2 * self.n if "stiffness" in self.vary else 0)
            + (self.n + 1 if "positions" in self.vary else 0)
            + self.launch_size
        )

    def layout(self, z) -> Layout:
        n, at = self.n, 0
        if "stiffness" in self.vary:
            lo, hi = (math.log(v) for v in self.stiffness)
            k = jnp.exp(lo + (hi - lo) * jax.nn.sigmoid(z[: 2 * n]))
            k_left, k_right, at = k[:n], k[n:], 2 * n
        else:
            k_left, k_right = (jnp.asarray(v) for v in self.fixed_stiffness)
        if "positions" in self.vary:
            free = self.tube_length - (n - 1) * self.min_gap
            s = jax.nn.softmax(z[at : at + n + 1])
            x = jnp.cumsum(free * s[:n] + jnp.where(jnp.arange(n) > 0, self.min_gap, 0.0))
            at += n + 1
        else:
            x = jnp.asarray(self.fixed_positions)
        if "launch" not in self.vary:
            return Layout(k_left, k_right, x)
        t = np.asarray(self.knot_times)
        w = z[at : at + t.size]
        p = jnp.exp(w - jnp.max(w))
        area = impulse_of(t, p)
        impulse = self.impulse
        if self.impulse_free:
            impulse = impulse * (1.0 + jax.nn.softplus(z[at + t.size]))
        return Layout(k_left, k_right, x, t, impulse * p / area)

    def launch_violations(self, lay: Layout) -> jnp.ndarray:
        """The thrust cap's normalised violation (1,) where one is set, else (0,)."""
        if "launch" not in self.vary or self.max_thrust is None:
            return jnp.zeros(0)
        return (jnp.max(lay.knot_forces) / self.max_thrust - 1.0)[None]

    def start(self, k_left, k_right, positions, forces=None) -> np.ndarray:
        """z of a layout (inside the bounds; a value on a bound moves 1e-6 of the range
        in); ``forces`` (M,) > 0 at ``knot_times`` (None: flat), rescaled to the impulse."""
        z = []
        if "stiffness" in self.vary:
            lo, hi = (math.log(v) for v in self.stiffness)
            frac = (np.log(np.concatenate([k_left, k_right])) - lo) / (hi - lo)
            frac = np.clip(frac, 1e-6, 1 - 1e-6)
            z.append(np.log(frac) - np.log1p(-frac))
        launch = []
        if "launch" in self.vary:
            f = np.ones(len(self.knot_times)) if forces is None else np.asarray(forces)
            launch = [np.log(f / np.max(f))]
            if self.impulse_free:  # the start's own impulse where it is above the least
                ratio = 1.0
                if forces is not None:
                    ratio = impulse_of(np.asarray(self.knot_times), f) / self.impulse
                launch.append([np.log(np.expm1(max(ratio - 1.0, 1e-6)))])
        if "positions" in self.vary:
            x = np.asarray(positions, np.float64)
            free = self.tube_length - (self.n - 1) * self.min_gap
            parts = np.diff(np.concatenate([[0.0], x])) - np.where(
                np.arange(self.n) > 0, self.min_gap, 0
            )
            parts = np.append(parts, self.tube_length - x[-1])
            check(
                "design.min_gap_m",
                self.min_gap,
                bool(np.all(parts > 0)),
                f"below the starting layout's smallest gap {np.min(np.diff(x)):.4g} m",
            )
            z.append(np.log(parts / free))
        return np.concatenate(z + launch)


def apply(params: Params, lay: Layout) -> Params:
    """``params`` with the graded layout and, where it has knots, the shaped launch
    (traceable; the count's slots exactly)."""
    g = params.gaskets.replace(
        stiffness=lay.stiffness_left, stiffness_right=lay.stiffness_right, positions=lay.positions
    )
    if lay.knot_forces is None:
        return params.replace(gaskets=g)
    launch = params.launch.replace(
        profile="piecewise", times=np.asarray(lay.knot_times), forces=lay.knot_forces
    )
    return params.replace(gaskets=g, launch=launch)


@dataclasses.dataclass(frozen=True)
class Robust:
    """``--robust`` with a graded layout (MODEL.md §13): J is ``measure`` of the hard J
    over the M search ``conditions`` (each normalised by the nominal baseline), and
    every [design] limit holds in each of them; ``fresh`` (seed ``fresh_seed``) scores
    the chosen layouts again on the full run."""

    measure: rb.Measure
    conditions: rb.Conditions
    fresh: rb.Conditions
    seed: int
    fresh_seed: int


def _under(params: Params, lay: Layout, sections: dict, factor) -> Params:
    """``params`` in one condition (its sections) with ``lay`` applied; the condition's
    relative k change per gasket (n,) acts on both walls' k (None: none)."""
    q = apply(params.replace(**sections), lay)
    if factor is None:
        return q
    g = q.gaskets
    return q.replace(
        gaskets=g.replace(
            stiffness=g.stiffness * (1.0 + factor),
            stiffness_right=g.stiffness_right * (1.0 + factor),
        )
    )


def _metrics_of(params: Params, lay: Layout, tau, c: rb.Conditions | None, reverse: bool = False):
    """The Metrics of ``lay``: nominal (``c`` None) or (M,) under each condition of ``c``.
    Under reverse mode the conditions run one after another, each rollout checkpointed,
    so the backward pass holds one condition's residuals, not M."""
    if c is None:
        return rollout(apply(params, lay), temperature=tau).metrics

    def one(cond):
        return rollout(_under(params, lay, *cond), temperature=tau).metrics

    if reverse:
        # Inside the checkpoint the rollout sees plain values, not reverse-mode
        # tracers, and writes its RK4 stages out: the form reverse mode takes anyway.
        return jax.lax.map(jax.checkpoint(one), (c.sections, c.factor))
    return jax.vmap(one)((c.sections, c.factor))


def _combined(goal: Goal, m: mx.Metrics, keys, values, measure: rb.Measure | None):
    """(J, g (L,)) of Metrics: nominal (``measure`` None), or the measure of J and the
    worst g over the conditions (M,)."""
    j, g = goal.value(m), violations(m, keys, values)
    if measure is None:
        return j, g
    return rb.aggregate(j, measure), (jnp.max(g, axis=-1) if keys else g)


def _worst(m: mx.Metrics) -> int:
    """The status of one run, or the worst of a batch's."""
    return int(np.max(mx.status(m)))


@dataclasses.dataclass(frozen=True)
class Goal:
    """J = w P/P₀ + (1 − w) F/F₀ + v V/V₀ (MODEL.md §9), references in one contact mode."""

    weight: float
    vibration_weight: float
    pitch_ref: float
    load_ref: float
    vibration_ref: float
    temperature: tuple[float, float]

    def value(self, m: mx.Metrics):
        v = jnp.maximum(m.vibration_left, m.vibration_right)
        return (
            self.weight * m.soft_pitch / self.pitch_ref
            + (1 - self.weight) * m.soft_load / self.load_ref
            + self.vibration_weight * v / self.vibration_ref
        )


def goal_for(
    params: Params,
    weight: float,
    vibration_weight: float,
    temperature: float,
    contact: str,
    tau=None,
) -> Goal:
    """The Goal normalised by ``params``' own layout in ``contact`` mode; the temperatures
    (τ_P, τ_F) are ``temperature`` × the smooth baseline's maxima unless ``tau`` is given."""
    if tau is None:
        m = _metrics(with_contact(params, "smooth"), (1.0, 1.0))
        tau = (
            temperature * max(float(m.pitch_sub), 1e-9),
            temperature * max(float(m.peak_load), 1e-9),
        )
    m = _metrics(with_contact(params, contact), tau)
    v = max(float(m.vibration_left), float(m.vibration_right), 1e-9)
    return Goal(weight, vibration_weight, float(m.soft_pitch), float(m.soft_load), v, tau)


def _metrics(params: Params, tau) -> mx.Metrics:
    """The Metrics of one run of ``params`` (τ_P, τ_F the smooth maxima's temperatures)
    by ``simulate``, whose programs take every value and the run length as data: every
    baseline, candidate and iterate of every count's run in one contact mode shares
    them, and so do the commands' own simulate runs."""
    return simulate(params, temperature=tau).metrics


def lagrangian(j, g, lam):
    """J plus the augmented-Lagrangian terms of the inequality constraints g ≤ 0
    (Powell–Hestenes–Rockafellar): Σ (max(0, λ + ρg)² − λ²)/(2ρ)."""
    return j + jnp.sum((jax.nn.relu(lam + RHO * g) ** 2 - lam**2) / (2 * RHO))


# Designs of at most this many variables take forward-mode gradients, larger ones
# reverse mode. benchmarks/gradient_k.py (default case, commands' path; RESULTS.md,
# "Reverse mode: a checkpoint per step"): forward mode costs 4.5 times J alone at
# K = 3, 5.8 at K = 7 and 7.0 at K = 10, compiling in 3.6-3.8 s; reverse mode 2.7 at
# any K, compiling in 11-12 s. Per gradient reverse mode is the cheaper at every K
# measured; over a 40-step run from a cold cache, counting compilation, the two are
# level near K = 4 (about 21 s each, interpolated) and reverse mode wins above it (at
# K = 3 forward mode saves 1 s cold and loses 6 s warm).
FORWARD_MAX = 4


def make_step(space: Space, params: Params, goal: Goal, limits: dict, rob: Robust | None = None):
    """The jitted Adam step in smooth contact: (z, opt state, λ, lr) → (z', state',
    λ', J, g); forward mode for at most FORWARD_MAX variables, else reverse mode
    (``jax.value_and_grad``) through the checkpointed rollout. With ``rob``, J and g
    are the robust ones over its search conditions.
    The limits' values are data of the program: other values reuse its compilation."""
    adam = optax.scale_by_adam()
    keys = tuple(limits)
    reverse = space.size > FORWARD_MAX
    c = None if rob is None else rob.conditions

    def f(z, lam, values):
        lay = space.layout(z)
        m = _metrics_of(params, lay, goal.temperature, c, reverse)
        j, g = _combined(goal, m, keys, values, None if rob is None else rob.measure)
        g = jnp.concatenate([g, space.launch_violations(lay)])
        return lagrangian(j, g, lam), (j, g)

    def value_and_grad(z, lam, values):
        if reverse:
            return jax.value_and_grad(f, has_aux=True)(z, lam, values)
        grad, aux = jax.jacfwd(f, has_aux=True)(z, lam, values)
        return (None, aux), grad

    @jax.jit
    def step(z, state, lam, lr, values):
        (_, (j, g)), grad = value_and_grad(z, lam, values)
        ok = jnp.isfinite(j) & jnp.all(jnp.isfinite(grad))
        upd, new = adam.update(jnp.where(ok, grad, 0.0), state, z)
        new = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new, state)
        lam = jnp.where(ok, jax.nn.relu(lam + RHO * g), lam)
        return jnp.where(ok, z - lr * upd, z), new, lam, j, g

    values = _limit_values(limits)
    return (lambda z, state, lam, lr: step(z, state, lam, lr, values)), adam


def _limit_values(limits: dict) -> jnp.ndarray:
    """The limits' values (L,), passed to a program as data."""
    return jnp.asarray(list(limits.values()), jnp.float64)


def make_score(space: Space, params: Params, goal: Goal, limits: dict, rob: Robust | None = None):
    """The hard-contact score of z: (J, g, Metrics (M,) with ``rob``) (``_judge``)."""
    judge = _judge(params, goal, limits, space, rob)
    return lambda z: judge(_layout_of(z, space))


def make_layout_score(
    params: Params, goal: Goal, limits: dict, space: Space, rob: Robust | None = None
):
    """The hard-contact score of a Layout: (J, g, Metrics) (``_judge``); the knot times
    (with a shaped launch) the space's."""
    knots = np.asarray(space.knot_times) if "launch" in space.vary else None
    judge = _judge(params, goal, limits, space, rob)

    def evaluate(lay: Layout):
        k_left, k_right, x, _, forces = (
            None if v is None else jnp.asarray(v, jnp.float64) for v in lay
        )
        return judge(Layout(k_left, k_right, x, knots, forces))

    return evaluate


def _judge(params: Params, goal: Goal, limits: dict, space: Space, rob: Robust | None):
    """Layout → (J, g, Metrics) in ``params``' contact: one run by ``simulate``
    (``_metrics``) or, with ``rob``, the M conditions in one vmapped program
    (``_metrics_under``). Both take the layout and the values as data, so a score
    compiles only z → Layout and the J and g of the metrics."""
    keys, values = tuple(limits), _limit_values(limits)
    measure = None if rob is None else rob.measure

    def judge(lay: Layout):
        if rob is None:
            m = _metrics(apply(params, lay), goal.temperature)
        else:
            times = None if lay.knot_times is None else tuple(float(t) for t in lay.knot_times)
            k_left, k_right, x, _, forces = lay
            m = _metrics_under(
                params, k_left, k_right, x, forces, rob.conditions, goal.temperature, times=times
            )
        j, g = _terms(goal, m, keys, values, measure)
        return j, jnp.concatenate([g, space.launch_violations(lay)]), m

    return judge


def _layout_of(z, space: Space) -> Layout:
    """``space.layout(z)`` by one small program per space, the knot times the space's."""
    lay = _layout_program(z, space)
    return lay if lay.knot_times is None else lay._replace(knot_times=np.asarray(space.knot_times))


@functools.partial(jax.jit, static_argnames=("space",))
def _layout_program(z, space: Space) -> Layout:
    return space.layout(z)


@functools.partial(jax.jit, static_argnames=("goal", "keys", "measure"))
def _terms(goal: Goal, m: mx.Metrics, keys, values, measure):
    return _combined(goal, m, keys, values, measure)


@functools.partial(jax.jit, static_argnames=("times",))
def _metrics_under(params: Params, k_left, k_right, x, forces, c: rb.Conditions, tau, times=None):
    """Metrics (M,) of a layout (k (n,) per wall [N/m], x (n,) [m], knot forces at the
    static knot ``times`` or None) under each condition of ``c``."""
    lay = Layout(k_left, k_right, x, None if times is None else np.asarray(times), forces)
    return _metrics_of(params, lay, tau, c)


def _under_all(params: Params, lay: Layout, tau, c: rb.Conditions, block: int):
    """Metrics (c.size,) of ``lay`` under every condition of ``c``, in blocks of
    ``block`` (one program for any sample size), as numpy."""
    times = None if lay.knot_times is None else tuple(float(t) for t in lay.knot_times)
    args = [None if v is None else jnp.asarray(v, jnp.float64) for v in lay]
    parts = []
    for part, real in rb.chunks(c, block):
        m = _metrics_under(params, args[0], args[1], args[2], args[4], part, tau, times=times)
        parts.append(jax.tree_util.tree_map(lambda a, r=real: np.asarray(a)[:r], m))
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)


# ---------------------------------------------------------------- the catalogue

# Passes of the rounding's coordinate search over the catalogue (each tries every
# variable one grade or one position step each way).
ROUNDING_PASSES = 2


def _cell_bounds(space: Space, step: float) -> tuple[int, int]:
    """On a grid of ``step`` [m]: the least gap in cells, and the top cell in the tube."""
    return math.ceil(space.min_gap / step - 1e-9), math.floor(space.tube_length / step + 1e-9)


def snap(lay: Layout, grades, step: float | None, space: Space):
    """The catalogue layout nearest ``lay``: each k to the nearest grade in log k (grade
    indices (n,) per wall; ``grades`` None: the k of ``lay``, as they are), and free
    positions, where ``step`` [m] is set, to multiples of it that keep ``space``'s least
    gap and the tube (integers (n,); None otherwise)."""

    def nearest(k):
        if grades is None:
            return np.asarray(k, np.float64)
        logs = np.log(np.asarray(grades))
        return np.abs(np.log(np.asarray(k))[:, None] - logs[None, :]).argmin(axis=1)

    cells = None
    if step is not None and "positions" in space.vary:
        gap, top = _cell_bounds(space, step)
        cells = np.rint(np.asarray(lay.positions) / step).astype(int)
        for i in range(1, space.n):
            cells[i] = max(cells[i], cells[i - 1] + gap)
        cells[-1] = min(cells[-1], top)
        for i in range(space.n - 2, -1, -1):
            cells[i] = min(cells[i], cells[i + 1] - gap)
        check(
            "design.position_step_mm",
            step * 1e3,
            cells[0] >= 0,
            f"fine enough to fit {space.n} gaskets {space.min_gap:g} m apart in the tube",
        )
    return nearest(lay.stiffness_left), nearest(lay.stiffness_right), cells


def catalogue_layout(grades, left, right, cells, step, space: Space) -> Layout:
    """The Layout of grade indices ``left``, ``right`` (``grades`` None: stiffnesses
    themselves) and position cells (None: the space's fixed positions)."""
    x = np.asarray(space.fixed_positions) if cells is None else np.asarray(cells) * step
    if grades is None:
        return Layout(left, right, x)
    g = np.asarray(grades)
    return Layout(g[left], g[right], x)


def round_to_catalogue(lay: Layout, grades, step, space: Space, evaluate):
    """A catalogue layout near ``lay`` by a coordinate search in hard contact: start at
    ``snap``, try each grade index and position cell one step each way (only the
    positions where ``grades`` is None), keep a move when
    it betters the key (feasible first, then hard J; infeasible ones by their worst
    violation), ROUNDING_PASSES passes. ``evaluate(Layout)`` → (J, g, Metrics).
    Returns (Layout, evaluations made); the caller verifies it on the full run."""
    left, right, cells = snap(lay, grades, step, space)
    count = [0]

    def with_knots(c: Layout) -> Layout:  # the launch, where there is one, as it is
        return c._replace(knot_times=lay.knot_times, knot_forces=lay.knot_forces)

    def key(left, right, cells):
        count[0] += 1
        j, g, m = evaluate(with_knots(catalogue_layout(grades, left, right, cells, step, space)))
        j, g = float(j), np.asarray(g)
        if feasible(g, _worst(m)) and np.isfinite(j):
            return (0, j)
        return (1, float(np.max(g, initial=0.0)) if _worst(m) == mx.OK else math.inf)

    best = key(left, right, cells)
    gap, top = (None, None) if cells is None else _cell_bounds(space, step)
    for _ in range(ROUNDING_PASSES):
        moved = False
        searched = [] if grades is None else [left, right]
        for arr in searched + ([] if cells is None else [cells]):
            for i in range(space.n):
                for d in (-1, 1):
                    trial = arr.copy()
                    trial[i] += d
                    if arr is cells:
                        lo = 0 if i == 0 else cells[i - 1] + gap
                        hi = top if i == space.n - 1 else cells[i + 1] - gap
                        if not lo <= trial[i] <= hi:
                            continue
                    elif not 0 <= trial[i] < len(grades):
                        continue
                    parts = [trial if a is arr else a for a in (left, right, cells)]
                    k = key(*parts)
                    if k < best:
                        best, moved = k, True
                        arr[i] = trial[i]
        if not moved:
            break
    return with_knots(catalogue_layout(grades, left, right, cells, step, space)), count[0]


# ---------------------------------------------------------------- the command's parts

LAUNCH_KNOTS = 7  # knots of a shaped launch where [design] sets no launch_knots


def knots_for(params: Params, table: DesignTable) -> tuple:
    """A shaped launch's knot times [s] (on the step grid, evenly over max_push_s,
    default the config's push), its impulse [N s] (impulse_Ns, default the config's;
    with min_impulse_Ns the least one), its thrust cap [N] (max_thrust_N or None) and
    whether the impulse is free above its least."""
    launch, dt = table.launch, float(params.sim.dt)
    push = launch.get("max_push_s", float(params.launch.push))
    room = float(params.sim.duration) - float(params.launch.time)
    check(
        "design.max_push_s",
        push,
        push <= room + 1e-12,
        f"<= sim.duration - launch.time = {room:g} s (the push ends inside the run)",
    )
    m = launch.get("launch_knots", LAUNCH_KNOTS)
    steps = np.rint(np.linspace(0.0, push, m) / dt)
    steps[-1] = np.floor(push / dt + 1e-9)  # the push ends on a step, not past max_push_s
    check(
        "design.launch_knots",
        m,
        bool(np.all(np.diff(steps) > 0)),
        f"at most {int(round(push / dt)) + 1} over {push:g} s at sim.dt = {dt:g} s",
    )
    times = tuple(float(k * dt) for k in steps)
    free = "min_impulse_Ns" in launch
    impulse = launch.get("min_impulse_Ns", launch.get("impulse_Ns", float(params.launch.impulse)))
    cap = launch.get("max_thrust_N")
    check(
        "design.max_thrust_N",
        cap,
        cap is None or cap >= impulse / times[-1] * (1 + 1e-9),
        f"> impulse / push = {impulse:g} N s / {times[-1]:g} s = {impulse / times[-1]:.6g} N "
        "(no push of that impulse and length stays under a lower cap)",
    )
    return times, impulse, cap, free


STEPS = 40
LR = 0.2


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One layout scored in hard contact on the full run."""

    layout: dict  # stiffness_left, stiffness_right, positions: lists [N/m], [m]
    objective: float
    metrics: dict  # metrics.summary
    constraints: list  # [{key, value, limit, satisfied, active}]
    feasible: bool


@dataclasses.dataclass(frozen=True)
class Result:
    weight: float
    vibration_weight: float
    count: int
    vary: tuple[str, ...]
    baseline: Candidate
    uniform: Candidate  # the best uniform stiffness at the same positions, same constraints
    graded: Candidate | None  # None: no feasible layout was found
    history: list  # [{step, smooth_objective, hard_objective, hard_feasible}]
    at_bounds: list  # one line per variable that ends on a bound
    steps: int
    interrupted: bool
    best_params: Params | None  # the catalogue layout where a catalogue is given
    rounded: Candidate | None = None  # the continuous layout rounded to the catalogue
    rounding_evaluations: int = 0
    base_params: Params | None = None  # the config's, for the figures
    rejected_steps: int = 0  # Adam steps skipped for a non-finite gradient
    robust: dict | None = None  # with --robust: the measure, the samples, the fresh scores


def _candidate(
    params: Params,
    lay: Layout,
    goal: Goal,
    limits: dict,
    launch: dict | None = None,
    rob: Robust | None = None,
) -> Candidate:
    """``lay`` scored in hard contact on the full run, against ``limits`` and, where
    the layout has knots, the shaped launch's ``launch`` limits. With ``rob`` the
    objective is the robust one over its search conditions, each limit's value the
    worst of them and the metrics the nominal run's."""
    p = apply(params, lay)
    m = _metrics(with_contact(p, "hard"), goal.temperature)
    keys, values = tuple(limits), tuple(limits.values())
    j, g = goal.value(m), np.asarray(violations(m, keys, values))
    s = mx.summary(m, p)
    status = _worst(m)
    limited = s
    if rob is not None:
        c = rob.conditions
        mc = _under_all(with_contact(params, "hard"), lay, goal.temperature, c, c.size)
        j, g = _combined(goal, mc, keys, values, rob.measure)
        g, status = np.asarray(g), max(status, _worst(mc))
        limited = s | _worst_values(mc, keys)
    constraint_rows = rows(limited, g, limits)
    layout = {
        "stiffness_left": [float(v) for v in lay.stiffness_left],
        "stiffness_right": [float(v) for v in lay.stiffness_right],
        "positions": [float(v) for v in lay.positions],
    }
    if lay.knot_forces is not None:
        constraint_rows += launch_rows(lay.knot_times, lay.knot_forces, launch or {})
        layout |= {
            "launch_times": [float(v) for v in lay.knot_times],
            "launch_forces": [float(v) for v in lay.knot_forces],
            "impulse_Ns": float(p.launch.impulse),
        }
    ok = feasible(g, status) and all(r["satisfied"] for r in constraint_rows)
    return Candidate(layout, float(j), s, constraint_rows, ok)


def _worst_values(m: mx.Metrics, keys) -> dict:
    """The worst value over a batch of each limited metric (summary units), by metric."""
    out = {}
    for k in keys:
        name, sense = CONSTRAINTS[k]
        v = np.asarray(mx.SCALAR_OF[name](m), np.float64)
        ok = bool(np.all(np.isfinite(v)))  # a condition without it breaks the limit
        out[name] = float(np.min(v) if sense == "min" else np.max(v)) if ok else None
    return out


def fresh_evaluation(params: Params, lay: Layout, goal: Goal, rob: Robust) -> dict:
    """``lay`` in hard contact on the full run under every fresh condition (blocks of
    the search's M): the distribution (mean, p90, max) of J, the sub-vehicle's pitch
    [deg], the combined load [N] and the vibration load [N]; the measure's value; the
    share of conditions that separate cleanly."""
    m = _under_all(
        with_contact(params, "hard"), lay, goal.temperature, rob.fresh, rob.conditions.size
    )
    j, st = np.asarray(goal.value(m)), mx.status(m)
    value = rb.judged(j[None], st[None], rob.measure)[0][0]
    return rb.sample_row(j, st, m, value)


def _bounds_hit(space: Space, lay: Layout) -> list:
    lo, hi = space.stiffness
    out = []
    sides = (("left", lay.stiffness_left), ("right", lay.stiffness_right))
    for side, ks in sides if "stiffness" in space.vary else ():
        for i, k in enumerate(np.asarray(ks)):
            frac = (math.log(k) - math.log(lo)) / (math.log(hi) - math.log(lo))
            if frac < 0.005 or frac > 0.995:
                bound = "lower" if frac < 0.5 else "upper"
                out.append(f"stiffness_{side}[{i}] = {k:.4g} N/m is on its {bound} bound")
    if "positions" in space.vary:
        x = np.asarray(lay.positions)
        gaps = np.diff(x)
        for i in np.flatnonzero(gaps < space.min_gap * 1.01):
            out.append(f"positions[{i + 1}] - positions[{i}] = {gaps[i]:.4g} m is on min_gap_m")
        if x[0] < 0.005:
            out.append(f"positions[0] = {x[0]:.4g} m is at the tube bottom")
        if x[-1] > space.tube_length - 0.005:
            out.append(f"positions[{space.n - 1}] = {x[-1]:.4g} m is at the tube exit")
    return out


@dataclasses.dataclass
class Progress:
    """What a graded checkpoint holds: the next step, Adam's z (size,), its state and
    the multipliers λ (L,), the history and the hard-feasible iterates so far (hard J,
    step, z), and what the run fixed before its first step."""

    step: int
    z: np.ndarray
    opt_state: object
    lam: np.ndarray
    history: list
    best: list
    k_uniform: float
    search_steps: int
    goals: tuple[Goal, Goal]  # hard, smooth


def _best_uniform(score, uniform_z, stiffness) -> float:
    """The best uniform stiffness under the limits at the run's positions [N/m]: a
    17-point log grid over the bounds, then 7 points around its best feasible one."""
    lo, hi = stiffness
    tried = {}
    for k in np.geomspace(lo, hi, 17):
        j, g, m = score(jnp.asarray(uniform_z(k)))
        tried[float(k)] = (float(j), feasible(g, _worst(m)))
    ok = [k for k, (j, f) in tried.items() if f and np.isfinite(j)]
    pick = min(ok, key=lambda k: tried[k][0]) if ok else min(tried, key=lambda k: tried[k][0])
    for k in np.geomspace(pick / 1.33, pick * 1.33, 7):
        k = float(np.clip(k, lo, hi))
        j, g, m = score(jnp.asarray(uniform_z(k)))
        tried[k] = (float(j), feasible(g, _worst(m)))
    ok = [k for k, (j, f) in tried.items() if f and np.isfinite(j)]
    return min(ok, key=lambda k: tried[k][0]) if ok else pick


def own_layout(params: Params) -> Layout:
    """The Layout of ``params``' own gaskets (its count's slots)."""
    n = int(round(float(params.gaskets.count)))
    g, slots = params.gaskets, params.gaskets.max_count
    k = np.broadcast_to(np.asarray(g.stiffness), (slots,))[:n]
    kr = (
        k
        if g.stiffness_right is None
        else np.broadcast_to(np.asarray(g.stiffness_right), (slots,))[:n]
    )
    return Layout(k, kr, np.asarray(geo.slot_positions(g))[:n])


def run(
    params: Params,
    table: DesignTable,
    weight: float,
    *,
    vibration_weight: float = 0.0,
    steps: int = STEPS,
    lr: float = LR,
    temperature: float = 0.01,
    search_steps=None,
    progress: bool = False,
    resume: Progress | None = None,
    checkpoint=None,
    checkpoint_every: int = 5,
    rob: Robust | None = None,
    reference: tuple[Params, Robust | None] | None = None,
) -> Result:
    """The graded optimisation of ``params`` (the config's own layout, trim solved, exact
    slots, ``table.count`` gaskets) at weight w; J normalised by that layout in each mode.

    ``search_steps``: the rollout length of the search (default: the hard baseline's
    exit plus 5 %); every reported candidate is scored on the full run.
    ``checkpoint(Progress)`` is called every ``checkpoint_every`` steps and on Ctrl-C;
    ``resume`` continues from one (the same params, table and settings).
    ``rob``: the robust design over its conditions (``Robust``), J normalised by the
    nominal baseline. ``reference``: (Params, its Robust) of another layout that is the
    baseline and normalises J instead of ``params``' own (a search over counts
    normalises every count by the config's layout)."""
    table.check_launch("launch" in table.vary)
    n = int(round(float(params.gaskets.count)))
    limits = table.limits
    k0, k0r, x0 = own_layout(params)[:3]
    grades = table.stiffness_grades
    stiffness = table.stiffness or (
        (grades[0], grades[-1]) if grades is not None and len(grades) > 1 else STIFFNESS
    )
    min_gap = MIN_GAP if table.min_gap_m is None else table.min_gap_m
    shaped = "launch" in table.vary
    space = Space(
        n,
        float(params.tube.length),
        stiffness,
        min_gap,
        table.vary,
        tuple(float(v) for v in x0),
        (tuple(float(v) for v in k0), tuple(float(v) for v in k0r)),
        *(knots_for(params, table) if shaped else ((), 0.0, None, False)),
    )
    full_hard = with_contact(params, "hard")
    # The config's own layout written out per gasket, as every candidate's is: its
    # runs share the candidates' programs (a scalar stiffness and no right-wall list
    # would be other leaves, so other programs).
    own = apply(params, Layout(k0, k0r, x0))
    if resume is not None:
        check(
            "--resume",
            np.size(resume.z),
            np.size(resume.z) == space.size,
            f"a checkpoint of {space.size} design variables, as this run has (it was "
            "written by another version or another [design]; start a new run)",
        )
        h0, s0 = resume.goals
        search_steps = resume.search_steps
    else:
        ref = own if reference is None else apply(reference[0], own_layout(reference[0]))
        h0 = goal_for(ref, weight, vibration_weight, temperature, "hard")
        s0 = goal_for(ref, weight, vibration_weight, temperature, "smooth", tau=h0.temperature)
    if search_steps is None and shaped:  # a softer push may exit later than the baseline
        search_steps = params.sim.n_steps
    if search_steps is None:
        exit_t = float(_metrics(with_contact(own, "hard"), h0.temperature).exit_time)
        if rob is not None:  # the slowest exit over the conditions
            c = rob.conditions
            exits = _under_all(full_hard, Layout(k0, k0r, x0), h0.temperature, c, c.size)
            exits = np.asarray(exits.exit_time)
            exit_t = float(np.max(exits)) if np.all(np.isfinite(exits)) else math.inf
        every = params.sim.save_every
        search_steps = params.sim.n_steps
        if np.isfinite(exit_t):
            blocks = math.ceil(exit_t * 1.05 / float(params.sim.dt) / every)
            search_steps = int(min(blocks * every, params.sim.n_steps))
    short = params.replace(sim=params.sim.replace(n_steps=int(search_steps)))
    if reference is None:
        baseline = _candidate(params, Layout(k0, k0r, x0), h0, limits, rob=rob)
    else:
        baseline = _candidate(reference[0], own_layout(reference[0]), h0, limits, rob=reference[1])
    launch = table.launch

    score = make_score(space, with_contact(short, "hard"), h0, limits, rob)

    # The best uniform stiffness under the same constraints, at the same positions:
    # a log grid, then a finer one around its best feasible point.
    # Without free stiffnesses (a shaped launch alone) the comparison is the start: the
    # config's gaskets with the config's push on the knots.
    # A shaped launch starts from the config's push sampled at the knots, rescaled to
    # the impulse: the config's own profile where the knots span its push. Knots past
    # its end start at 5 % of its peak, not 0: the forces are exp(w), and a knot near
    # zero has a gradient near zero and would never grow.
    f0 = None
    if shaped:
        t = np.asarray(space.knot_times)
        f0 = np.broadcast_to(np.asarray(params.launch.thrust_at(t), np.float64), t.shape)
        f0 = np.where(t <= float(params.launch.push) + 1e-12, f0, 0.0)
        f0 = np.maximum(f0, 0.05 * max(float(np.max(f0)), 1.0))

    def uniform_z(k):
        if "stiffness" not in table.vary:
            return space.start(k0, k0r, x0, f0)
        return space.start(np.full(n, k), np.full(n, k), x0, f0)

    if resume is not None:
        k_uniform = resume.k_uniform
    elif "stiffness" in table.vary:
        k_uniform = _best_uniform(score, uniform_z, stiffness)
    else:
        k_uniform = float(np.mean(k0))
    uniform_lay = space.layout(jnp.asarray(uniform_z(k_uniform)))
    uniform = _candidate(params, uniform_lay, h0, limits, launch, rob)

    step, adam = make_step(space, with_contact(short, "smooth"), s0, limits, rob)
    if resume is None:
        z = jnp.asarray(uniform_z(k_uniform))
        at = Progress(
            0,
            z,
            adam.init(z),
            jnp.zeros(len(limits) + space.launch_violations(uniform_lay).size),
            [],
            [],
            k_uniform,
            int(search_steps),
            (h0, s0),
        )
    else:
        at = resume
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, initial=at.step, unit="step", desc="graded", leave=False)
    interrupted = False
    last = None
    try:
        for i in range(at.step, steps + 1):
            j_h, g_h, m_h = score(at.z)
            ok_h = bool(feasible(g_h, _worst(m_h)) and np.isfinite(float(j_h)))
            best = at.best + ([(float(j_h), i, np.asarray(at.z))] if ok_h else [])
            row = {"step": i, "hard_objective": float(j_h), "hard_feasible": ok_h}
            if i == steps:
                last = at  # what a resume starts from: it scores step i again, or steps on
                at = dataclasses.replace(
                    at,
                    step=i + 1,
                    best=best,
                    history=at.history + [row | {"smooth_objective": None}],
                )
                break
            frac = i / max(steps, 1)
            rate = lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * frac)))
            z, state, lam, j_s, _ = step(at.z, at.opt_state, at.lam, rate)
            taken = bool(np.any(np.asarray(z) != np.asarray(at.z)))  # False: a non-finite gradient
            history = at.history + [row | {"smooth_objective": float(j_s), "step_taken": taken}]
            at = dataclasses.replace(
                at, step=i + 1, z=z, opt_state=state, lam=lam, history=history, best=best
            )
            if checkpoint is not None and at.step % checkpoint_every == 0:
                checkpoint(at)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(hard_J=f"{float(j_h):.4g}")
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    if checkpoint is not None:  # at Ctrl-C, and at the end: a resume only verifies
        checkpoint(at if interrupted or last is None else last)
    history, best = at.history, at.best
    # The best few hard-feasible iterates, verified on the full run in order.
    graded = None
    for _, _, zb in sorted(best, key=lambda b: b[0])[:5]:
        c = _candidate(params, space.layout(jnp.asarray(zb)), h0, limits, launch, rob)
        if c.feasible:
            graded, lay = c, space.layout(jnp.asarray(zb))
            break
    final = None if graded is None else Layout(*(None if v is None else np.asarray(v) for v in lay))
    rounded, evaluations = None, 0
    catalogue = (grades is not None and "stiffness" in table.vary) or (
        table.position_step is not None and "positions" in table.vary
    )
    if graded is not None and catalogue:
        evaluate = make_layout_score(with_contact(short, "hard"), h0, limits, space, rob)
        grades_used = grades if "stiffness" in table.vary else None  # fixed k stay as given
        final, evaluations = round_to_catalogue(
            final, grades_used, table.position_step, space, evaluate
        )
        rounded = _candidate(params, final, h0, limits, launch, rob)
        if not rounded.feasible:
            final = None
    best_params = None if final is None else apply(params, final)
    robust_out = None
    if rob is not None:
        robust_out = {"measure": str(rob.measure), "samples": rob.conditions.size, "seed": rob.seed}
    if rob is not None and interrupted:  # Ctrl-C: the fresh sample waits for the resume
        robust_out["evaluation"] = None
    elif rob is not None:
        chosen = {"best_uniform": uniform_lay, "graded": None if graded is None else lay}
        if rounded is not None:
            chosen["rounded"] = final
        robust_out |= {
            "contact": "hard",
            "search_steps": int(search_steps),
            "evaluation": {
                "samples": rob.fresh.size,
                "seed": rob.fresh_seed,
                "run": "full",
                **{
                    name: None if v is None else fresh_evaluation(params, v, h0, rob)
                    for name, v in chosen.items()
                },
            },
        }
    return Result(
        weight,
        vibration_weight,
        n,
        table.vary,
        baseline,
        uniform,
        graded,
        history,
        [] if graded is None else _bounds_hit(space, lay),
        len(history) - 1,
        interrupted,
        best_params,
        rounded,
        evaluations,
        params,
        sum(not r.get("step_taken", True) for r in history),
        robust_out,
    )


def chosen(r: Result) -> Candidate | None:
    """The layout a run returns: the catalogue one where there is a catalogue."""
    return r.rounded if r.rounded is not None else r.graded


def best_of_counts(results: dict) -> Result:
    """Of graded runs {count: Result}, the one whose returned layout (verified, every
    limit met) has the least hard J; where none has one, a graded layout whose
    catalogue rounding failed, else the least feasible uniform, else the least J."""
    ok = [r for r in results.values() if r.best_params is not None]
    if ok:
        return min(ok, key=lambda r: chosen(r).objective)
    for pick in (lambda r: r.graded is not None, lambda r: r.uniform.feasible, lambda r: True):
        left = [r for r in results.values() if pick(r)]
        if left:
            return min(left, key=lambda r: r.uniform.objective)
    raise ValueError("no count was run")


def count_rows(results: dict) -> list[dict]:
    """result.json's ``count_search``: per count, the best uniform's and the returned
    layout's hard J (None: no layout met every limit) and its folder."""
    return [
        {
            "count": n,
            "folder": f"count-{n}",
            "best_uniform": r.uniform.objective if r.uniform.feasible else None,
            "graded": None if r.best_params is None else chosen(r).objective,
            "interrupted": r.interrupted,
        }
        for n, r in sorted(results.items())
    ]


def count_lines(results: dict, picked: int) -> str:
    """The console's table of a search over counts."""
    lines = ["optimize: count   best uniform J   graded J"]
    for row in count_rows(results):
        u, g = (
            "n/a" if row[k] is None else format(row[k], ".5g") for k in ("best_uniform", "graded")
        )
        mark = "  <- chosen" if row["count"] == picked else ""
        lines.append(f"optimize: {row['count']:5d}   {u:>14s}   {g:>8s}{mark}")
    return "\n".join(lines)


def as_dict(r: Result, counts: dict | None = None) -> dict:
    """result.json: every candidate by name, with its constraints and the table's
    metrics; with ``counts`` ({count: Result}), the search over counts too."""

    def cand(c: Candidate | None):
        if c is None:
            return None
        row = design_table.column(c.objective, c.metrics)
        return {
            "layout": c.layout,
            "table": row,
            "constraints": c.constraints,
            "feasible": c.feasible,
            "status": c.metrics["status"],
        }

    return {
        "layout": "graded",
        "launch": "shaped" if "launch" in r.vary else "constant",
        "weight": r.weight,
        "vibration_weight": r.vibration_weight,
        "count": r.count,
        "vary": list(r.vary),
        "contact": "hard",
        "steps": r.steps,
        "interrupted": r.interrupted,
        "baseline": cand(r.baseline),
        "best_uniform": cand(r.uniform),
        "graded": cand(r.graded),
        "graded_over_uniform": None
        if r.graded is None
        else r.graded.objective / r.uniform.objective,
        "rounded": cand(r.rounded),
        "rounding_evaluations": r.rounding_evaluations,
        "rounded_over_graded": None
        if r.rounded is None
        else r.rounded.objective / r.graded.objective,
        "at_bounds": r.at_bounds,
        "rejected_steps": r.rejected_steps,
        "robust": r.robust,
        "history": r.history,
    } | ({} if counts is None else {"count_search": count_rows(counts)})


def report(r: Result) -> str:
    """The console table: baseline, best uniform and graded layouts in physical units."""
    gaskets = "stiffness" in r.vary or "positions" in r.vary
    names = ("best uniform", "graded") if gaskets else ("start", "shaped")
    if gaskets and "launch" in r.vary:
        names = ("best uniform", "graded+launch")
    cols = [("baseline", r.baseline), (names[0], r.uniform), (names[1], r.graded)]
    if r.rounded is not None:
        cols.append(("catalogue", r.rounded))
    what = "graded layout" if gaskets else "shaped launch"
    if gaskets and "launch" in r.vary:
        what = "graded layout with a shaped launch"
    lines = [
        f"{what}, n = {r.count}, w = {r.weight:g}, varying {' and '.join(r.vary)}"
        f"{', vibration weight ' + format(r.vibration_weight, 'g') if r.vibration_weight else ''}"
        f" (hard contact, full run){'; interrupted' if r.interrupted else ''}"
    ]
    lines += design_table.lines(
        [
            (name, None if c is None else design_table.column(c.objective, c.metrics))
            for name, c in cols
        ]
    )
    chosen = r.rounded if r.rounded is not None else r.graded
    if chosen is not None:
        lines += design_table.constraint_lines(chosen.constraints)
        if "launch_forces" in chosen.layout:
            knots = zip(chosen.layout["launch_times"], chosen.layout["launch_forces"])
            lines.append(
                "  launch thrust [kN] at t - t_0 [s]: "
                + ", ".join(f"{f / 1e3:.1f} @ {t:.4g}" for t, f in knots)
                + f" (impulse {chosen.layout['impulse_Ns']:.6g} N s)"
            )
        lines.append(
            f"  {names[1]} J / {names[0]} J = {r.graded.objective / r.uniform.objective:.3f}"
            + (
                ""
                if gaskets
                else f"; / baseline J = {r.graded.objective / r.baseline.objective:.3f}"
            )
        )
        if r.rounded is not None:
            lines.append(
                f"  catalogue J / graded J = {r.rounded.objective / r.graded.objective:.3f}"
                f" ({r.rounding_evaluations} hard-contact evaluations)"
            )
    if r.robust is not None:
        rr, ev = r.robust, r.robust["evaluation"]
        lines.append(
            f"  robust: hard-mode J above is the {rr['measure']} of J over {rr['samples']} "
            "conditions (seed "
            f"{rr['seed']}), each limit's value their worst; the other rows are nominal"
        )
        for name in ("best_uniform", "graded", "rounded") if ev is not None else ():
            e = ev.get(name)
            if e is not None:
                o = e["objective"]
                lines.append(
                    f"  fresh sample of {ev['samples']}, {name.replace('_', ' ')}: "
                    f"{rr['measure']} {e['robust_objective']:.4g}, mean J {o['mean']:.4g}, "
                    f"p90 {o['p90']:.4g}, max {o['max']:.4g}, "
                    f"{100 * e['valid_fraction']:.0f} % separate cleanly"
                )
    return "\n".join(lines)


def write(
    out, r: Result, *, plots: bool = True, extra: dict | None = None, counts: dict | None = None
) -> None:
    """result.json, best.toml (the verified layout, runnable; ``extra`` tables added, the
    robust run's [uncertainty]), layout.png, envelopes.png and, with a shaped launch,
    launch.png."""
    from pathlib import Path

    from optimize import store
    from sepjax.config import as_run
    from sepjax.output.files import write_record

    out = Path(out)
    write_record(out / "result.json", as_dict(r, counts))
    if r.best_params is not None:
        store.write_toml(out / "best.toml", as_run(r.best_params) | (extra or {}))
    if plots:
        from optimize.plots import envelope_figure, launch_figure, layout_figure

        layout_figure(out / "layout.png", r)
        if r.graded is not None:
            envelope_figure(out / "envelopes.png", r)
        if "launch" in r.vary and r.best_params is not None:
            launch_figure(out / "launch.png", r.base_params, r.best_params)


# ---------------------------------------------------------------- checkpoints
def save_checkpoint(out: Path, at) -> None:
    """checkpoint.npz of a graded run (a ``Progress``), written atomically."""
    leaves = jax.tree_util.tree_leaves(at.opt_state)
    arrays = {f"opt_{i}": np.asarray(a) for i, a in enumerate(leaves)}
    h = at.history
    arrays.update(
        layout=np.asarray("graded"),
        step=np.asarray(at.step),
        z=np.asarray(at.z),
        lam=np.asarray(at.lam),
        history_step=np.asarray([r["step"] for r in h], np.int64),
        history_hard=np.asarray([r["hard_objective"] for r in h], np.float64),
        history_feasible=np.asarray([r["hard_feasible"] for r in h], bool),
        history_taken=np.asarray([float(r.get("step_taken", np.nan)) for r in h], np.float64),
        history_smooth=np.asarray(
            [np.nan if r["smooth_objective"] is None else r["smooth_objective"] for r in h],
            np.float64,
        ),
        best_objective=np.asarray([b[0] for b in at.best], np.float64),
        best_step=np.asarray([b[1] for b in at.best], np.int64),
        best_z=np.asarray([b[2] for b in at.best], np.float64).reshape(len(at.best), np.size(at.z)),
        k_uniform=np.asarray(at.k_uniform),
        search_steps=np.asarray(at.search_steps),
        goals=np.asarray([_goal_row(g) for g in at.goals]),
    )
    atomic_write(out / "checkpoint.npz", lambda f: np.savez(f, **arrays))


def _goal_row(g) -> list[float]:
    return [g.weight, g.vibration_weight, g.pitch_ref, g.load_ref, g.vibration_ref, *g.temperature]


def load_checkpoint(out: Path):
    """The ``Progress`` in ``out``/checkpoint.npz. A one-line ValueError when it
    is missing or not a graded run's."""
    if not (out / "checkpoint.npz").is_file():
        raise ValueError(f"--resume {out}: no checkpoint.npz there (a run stopped before step 1)")
    with np.load(out / "checkpoint.npz") as f:
        d = {k: f[k] for k in f.files}
    if str(d.get("layout", "")) != "graded":
        raise ValueError(f"{out}/checkpoint.npz: not a graded run's checkpoint")
    treedef = jax.tree_util.tree_structure(optax.scale_by_adam().init(jnp.zeros_like(d["z"])))
    opt_state = jax.tree_util.tree_unflatten(
        treedef, [d[f"opt_{i}"] for i in range(treedef.num_leaves)]
    )
    taken = d.get("history_taken", np.full(len(d["history_step"]), np.nan))  # NaN: not kept
    history = [
        {
            "step": int(s),
            "hard_objective": float(j),
            "hard_feasible": bool(ok),
            "smooth_objective": None if np.isnan(v) else float(v),
        }
        | ({} if np.isnan(t) else {"step_taken": bool(t)})
        for s, j, ok, v, t in zip(
            d["history_step"],
            d["history_hard"],
            d["history_feasible"],
            d["history_smooth"],
            taken,
        )
    ]
    best = [
        (float(j), int(s), z) for j, s, z in zip(d["best_objective"], d["best_step"], d["best_z"])
    ]
    goals = tuple(
        Goal(*(float(v) for v in row[:5]), (float(row[5]), float(row[6]))) for row in d["goals"]
    )
    return Progress(
        int(d["step"]),
        d["z"],
        opt_state,
        d["lam"],
        history,
        best,
        float(d["k_uniform"]),
        int(d["search_steps"]),
        goals,
    )
