"""Robust gasket design (MODEL.md §13): J over sampled launch conditions.

The conditions come from the config's ``[uncertainty]`` table
(``sepjax.uncertainty``), drawn once from its seed, so every step sees the
same M conditions (common random numbers). A design's robust objective is a
risk measure of its M values of J (each normalised by the nominal baseline,
so J = 1 is the config's own design at nominal conditions):

* ``mean``: their average;
* ``cvar:a``: the conditional value at risk at level a, the mean of the worst
  (1 − a)·M values (the discrete Rockafellar–Uryasev form: a fractional count
  weights the next value by its fraction). ``cvar:0`` is the mean.

``optimise`` starts from the nominal optimum (``optimize.loop``), takes Adam
steps on the smooth robust objective at its count (one vmapped batch of M
conditions per step, forward-mode gradient), and keeps the best of the
nominal optimum, Adam's best and last design and the best one's n ± 1 by the
hard-mode robust objective. ``evaluate`` scores designs in hard mode on the
full run over a fresh sample.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from optimize import design as dz
from optimize import loop
from optimize import objective as ob
from sepjax import batch
from sepjax import metrics as mx
from sepjax import uncertainty as un
from sepjax.config import ConfigError
from sepjax.integrate import rollout
from sepjax.keypath import KeyPath

FRESH_SAMPLES = 256  # conditions of the final, fresh evaluation (at least)
FRESH_SEED_OFFSET = 1_000_003  # the fresh sample's seed: the config's seed plus this
STEPS = 10  # Adam steps on the robust objective by default


@dataclasses.dataclass(frozen=True)
class Measure:
    """``mean`` or ``cvar`` at ``level`` in [0, 1)."""

    kind: str
    level: float = 0.0

    def __str__(self):
        return "mean" if self.kind == "mean" else f"cvar:{self.level:g}"


def parse_measure(text: str) -> Measure:
    """``mean`` or ``cvar:a`` with a in [0, 1); one-line ConfigError otherwise."""
    if text == "mean":
        return Measure("mean")
    kind, _, level = text.partition(":")
    try:
        a = float(level)
    except ValueError:
        a = math.nan
    if kind != "cvar" or not (0.0 <= a < 1.0):
        raise ConfigError(
            f"--robust {text!r}: must be mean or cvar:a with a in [0, 1), e.g. cvar:0.9"
        )
    return Measure("cvar", a)


def cvar(j, level: float):
    """The mean of the worst (1 − level)·M values of ``j`` (M,), a fractional last one
    weighted by its fraction (traceable; level 0 gives the mean)."""
    m = j.shape[-1]
    k = (1.0 - level) * m
    worst = -jnp.sort(-j, axis=-1)  # descending
    w = jnp.clip(k - jnp.arange(m), 0.0, 1.0)  # 1 for the first ⌊k⌋, then the fraction
    return jnp.sum(worst * w, axis=-1) / k


def aggregate(j, measure: Measure):
    """The robust objective of J values (…, M)."""
    return jnp.mean(j, axis=-1) if measure.kind == "mean" else cvar(j, measure.level)


SECTIONS = ("env", "uuv", "sub", "tube", "gaskets", "launch")  # what a condition may change


@functools.partial(
    jax.tree_util.register_dataclass, data_fields=["sections", "factor"], meta_fields=[]
)
@dataclasses.dataclass(frozen=True)
class Conditions:
    """M launch conditions, applied once (derived keys and trim redone per condition):
    the parameter sections of each (leading axis M) and the relative k_e change of each
    gasket slot (M, N_max), which acts on whatever k_e a design sets (None: none)."""

    sections: dict
    factor: object = None

    @property
    def size(self) -> int:
        return int(np.shape(jax.tree_util.tree_leaves(self.sections)[0])[0])


@functools.partial(jax.jit, static_argnames=("sig", "derived", "retrim"))
def _applied(base, rows, *, sig, derived, retrim):
    q = jax.vmap(lambda r: un.apply_keys(base, sig, r, derived, retrim))(rows)
    return {s: getattr(q, s) for s in SECTIONS}


def _build(
    cfg, base, sig, rows: dict, factor, block: int | None = None, pad: bool = True
) -> Conditions:
    """Conditions from drawn or chosen ``rows`` {key: (M,)}, applied in blocks of
    ``block`` rows (one compiled program for samples of any size); the design sets Δl,
    so the gasket spacing is not derived again. ``pad``: on the uniform optimiser's
    padded slots (else ``base``'s own, as the graded optimiser runs them)."""
    if pad:
        base = dz.padded(base)  # the sections replace the optimiser's (padded) ones
    derived = tuple(k for k in cfg.derived_keys if k != "gaskets.spacing")
    m = len(next(iter(rows.values()))) if rows else len(factor)
    if not sig:  # nothing but the gasket tolerance changes: the base as it is
        sections = {
            s: jax.tree_util.tree_map(
                lambda a: jnp.broadcast_to(a, (m, *jnp.shape(a))), getattr(base, s)
            )
            for s in SECTIONS
        }
    else:
        block = block or m
        parts = []
        for lo in range(0, m, block):
            real = min(block, m - lo)
            part = {
                k: np.concatenate(
                    [v[lo : lo + real], np.repeat(v[lo + real - 1 : lo + real], block - real, 0)]
                )
                for k, v in rows.items()
            }
            out = _applied(base, part, sig=sig, derived=derived, retrim=cfg.needs_trim)
            parts.append(jax.tree_util.tree_map(lambda a, r=real: a[:r], out))
        sections = jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *parts)
    return Conditions(sections, None if factor is None else jnp.asarray(factor))


def conditions(
    cfg,
    unc: un.Uncertainty,
    base,
    samples: int,
    seed: int,
    block: int | None = None,
    pad: bool = True,
) -> Conditions:
    """The M = ``samples`` conditions of ``unc`` drawn from ``seed``, on ``base``'s Params
    (applied in blocks of ``block``, default all at once; ``pad`` as in ``_build``, and
    without it the per-gasket factor (M, n) of ``base``'s n slots: the first n columns
    of the padded draw, so both optimisers see the same scatter on the same gaskets)."""
    sig = []
    for path, relative in un.signature(unc):
        if path.key == "gaskets.stiffness":
            if not relative:
                raise ConfigError(
                    "uncertainty.gaskets.stiffness: the optimiser sets k_e; give a relative "
                    'tolerance, e.g. "relative_normal:0:0.1"'
                )
            continue
        sig.append((path, relative))
    rows = un.draw(unc, dz.slots(base), samples, seed)
    factor = rows.pop("gaskets.stiffness", None)
    if factor is not None and not pad:
        factor = factor[:, : int(base.gaskets.max_count)]
    return _build(cfg, base, tuple(sig), rows, factor, block, pad)


def given(cfg, base, rows: dict, block: int | None = None) -> Conditions:
    """Conditions of chosen values {key: (M,) values} (a grid over the envelope)."""
    sig = tuple((KeyPath.parse(k), False) for k in rows)
    rows = {k: np.asarray(v, np.float64) for k, v in rows.items()}
    return _build(cfg, base, sig, rows, None, block)


def sample_terms(d: dz.Design, params, obj: ob.Objective, c: Conditions) -> ob.Terms:
    """Terms of design ``d`` under every condition of ``c`` (leading axis M; traceable)."""

    def one(sections, factor):
        q = dz.apply(params.replace(**sections), d)
        if factor is not None:
            q = q.replace(gaskets=q.gaskets.replace(stiffness=q.gaskets.stiffness * (1.0 + factor)))
        return ob.score(rollout(q, temperature=obj.temperature).metrics, d, q, obj)

    return jax.vmap(one)(c.sections, c.factor)


def robust_value(d, params, obj, c: Conditions, measure: Measure):
    t = sample_terms(d, params, obj, c)
    return aggregate(t.objective, measure), t


@jax.jit
def _hard_block(k, n, s, params, obj, c):
    """Sample Terms of C designs (C,) under every condition: (C, M)."""
    return jax.vmap(lambda a, b, e: sample_terms(dz.Design(a, b, e), params, obj, c))(k, n, s)


jax.tree_util.register_static(Measure)


def judged(objective, status, measure: Measure):
    """(robust objective (C,), status (C,)) of J (C, M) and statuses (C, M): a design is OK
    only when every condition separates, else it carries its worst status."""
    status = np.asarray(status)
    worst = np.where(np.all(status == mx.OK, axis=1), mx.OK, np.max(status, axis=1))
    return np.asarray(aggregate(jnp.asarray(objective), measure)), worst


def hard_block(designs, params, obj, c: Conditions, measure: Measure):
    """(robust objective (C,), status (C,), Terms (C, M)) of the designs (C, 3) in hard mode."""
    designs = np.asarray(designs, np.float64)
    t = batch.spread(
        _hard_block, (*designs.T, params, obj, c), (True, True, True, False, False, False)
    )
    return (*judged(t.objective, mx.status(t.metrics), measure), t)


@jax.jit
def _robust_step(z, count, state, lr, params, obj, bounds, c, measure):
    def f(z):
        v, t = robust_value(dz.from_unconstrained(z, count, bounds), params, obj, c, measure)
        return v, (v, t.objective)

    g, (v, js) = jax.jacfwd(f, has_aux=True)(z)
    ok = jnp.isfinite(v) & jnp.all(jnp.isfinite(g))
    upd, new_state = loop.ADAM.update(jnp.where(ok, g, 0.0), state, z)
    new_state = jax.tree_util.tree_map(lambda a, b: jnp.where(ok, a, b), new_state, state)
    return jnp.where(ok, z - lr * upd, z), new_state, v, js


def scalar_objective(o: ob.Objective) -> ob.Objective:
    """The first weight's Objective of a (K,)-batched one, as plain floats."""
    return ob.Objective(
        *(
            float(np.ravel(np.asarray(v))[0])
            for v in (o.weight, o.pitch_ref, o.load_ref, o.tau_pitch, o.tau_load)
        )
    )


def with_steps(params, n: int):
    return params.replace(sim=params.sim.replace(n_steps=int(n)))


def chunks(c: Conditions, size: int):
    """``c`` in blocks of ``size`` conditions, the last padded with its own last row:
    yields (block, how many of its rows are real)."""
    for lo in range(0, c.size, size):
        real = min(size, c.size - lo)

        def part(a, lo=lo, real=real):
            a = a[lo : lo + real]
            return jnp.concatenate([a, jnp.repeat(a[-1:], size - real, 0)])

        yield jax.tree_util.tree_map(part, c), real


def full_run_block(setup: loop.Setup, pair, c: Conditions, size: int):
    """Hard-mode, full-run sample Terms of two designs ``pair`` (2, 3) under every
    condition of ``c``, in blocks of ``size`` conditions (one compiled program for
    the search length and the final evaluation): Terms (2, c.size)."""
    obj = scalar_objective(setup.obj_hard)
    parts = []
    for block, real in chunks(c, size):
        pair = np.asarray(pair, np.float64)
        t = batch.spread(
            _hard_block,
            (*pair.T, setup.hard, obj, block),
            (False, False, False, False, False, True),
            out_axis=1,
        )
        parts.append(jax.tree_util.tree_map(lambda a, r=real: np.asarray(a)[:, :r], t))
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a, axis=1), *parts)


def search_length(setup: loop.Setup, c: Conditions, design) -> int:
    """Steps past the slowest exit of ``design`` over the conditions (hard mode, full run)."""
    t = full_run_block(setup, np.stack([design, design]), c, c.size)
    exits = np.asarray(t.metrics.exit_time)
    slowest = float(np.nanmax(exits)) if np.any(np.isfinite(exits)) else math.inf
    return loop.search_steps(setup.base, slowest)


def optimise(
    setup: loop.Setup,
    nominal,
    c: Conditions,
    measure: Measure,
    *,
    steps: int,
    lr: float,
    progress=None,
):
    """Adam on the robust objective from the nominal optimum ``nominal`` (3,).

    Returns a dict: the chosen design (3,), its hard robust objective on the M
    conditions, every candidate's, Adam's history [(step, smooth robust J)] and
    whether it was interrupted.
    """
    n_search = search_length(setup, c, nominal)
    smooth = with_steps(setup.smooth, n_search)
    obj_s = scalar_objective(setup.obj_smooth)
    b = setup.bounds
    count = jnp.asarray(float(nominal[1]))
    z = dz.to_unconstrained(dz.Design(*nominal), b, 0.02)
    state = loop.ADAM.init(z)
    best_z, best_v, history, interrupted = z, np.inf, [], False
    try:
        for i in range(steps):
            rate = loop.learning_rate(i, lr, steps)
            z_new, state, v, _ = batch.spread(
                _robust_step,
                (z, count, state, rate, smooth, obj_s, b, c, measure),
                (False,) * 7 + (True, False),
                out_axis=None,
            )
            v = float(v)
            history.append((i, v, *np.asarray(loop.designs_of(z[None], count[None], b))[0]))
            if np.isfinite(v) and v < best_v:
                best_z, best_v = z, v
            z = z_new
            if progress is not None:
                progress(i + 1, v)
    except KeyboardInterrupt:
        if jax.process_count() > 1:  # the others may be a step apart: no common finish
            raise
        interrupted = True
    best = loop.designs_of(best_z[None], count[None], b)[0]
    last = loop.designs_of(z[None], count[None], b)[0]
    up, down = loop.neighbour_counts(best, b)
    cand = np.stack([np.asarray(nominal, np.float64), best, last, up[0], down[0]])
    # Scored on the full run in pairs: the program of ``search_length`` and ``evaluate``.
    pairs = np.concatenate([cand, cand[-1:]])
    t = [full_run_block(setup, pairs[i : i + 2], c, c.size) for i in range(0, 6, 2)]
    j = np.concatenate([np.asarray(x.objective) for x in t])[:5]
    values, status = judged(j, np.concatenate([mx.status(x.metrics) for x in t])[:5], measure)
    pick = int(loop.choose(values[None], status[None])[0])
    return {
        "design": cand[pick],
        "objective": float(values[pick]),
        "status": int(status[pick]),
        "candidates": cand,
        "candidate_objectives": values,
        "history": history,
        "search_steps": n_search,
        "interrupted": interrupted,
    }


def distribution(values) -> dict:
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "p90": None, "max": None}
    return {"mean": float(np.mean(v)), "p90": float(np.quantile(v, 0.9)), "max": float(np.max(v))}


def evaluate(setup: loop.Setup, pair, c: Conditions, measure: Measure, size: int) -> list[dict]:
    """Two designs ``pair`` (2, 3) in hard mode on the full run under every condition of
    ``c`` (blocks of ``size``): the distribution of J, sub-vehicle pitch [deg], peak
    load [N] and vibration load [N], the measure's value and the share of conditions that separate cleanly."""
    t = full_run_block(setup, np.asarray(pair, np.float64), c, size)
    st = mx.status(t.metrics)
    values, _ = judged(t.objective, st, measure)
    return [
        sample_row(
            np.asarray(t.objective)[i],
            st[i],
            jax.tree_util.tree_map(lambda a, i=i: np.asarray(a)[i], t.metrics),
            values[i],
        )
        for i in range(2)
    ]


def sample_row(j, status, m, value) -> dict:
    """One design over a sample of conditions: J (M,), statuses (M,), Metrics (M,) and
    the measure's value → the distribution (mean, p90, max) of J, the sub-vehicle's
    pitch [deg], the peak load [N] and the vibration load [N], the value, the share of
    conditions that separate cleanly and the count of each status."""
    return {
        "objective": distribution(j),
        "robust_objective": float(value),
        "pitch_sub_deg": distribution(np.degrees(np.asarray(m.pitch_sub))),
        "peak_load_N": distribution(np.asarray(m.peak_load)),
        "vibration_load_N": distribution(np.asarray(mx.SCALAR_OF["vibration_load_N"](m))),
        "valid_fraction": float(np.mean(status == mx.OK)),
        "statuses": {mx.STATUS[s]: int(np.sum(status == s)) for s in np.unique(status)},
    }
