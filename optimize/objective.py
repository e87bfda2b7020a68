"""The design objective J of MODEL.md §9 and its gradient.

    J = w · P/P₀ + (1 − w) · F/F₀ + penalties

P and F are the smooth maxima over stage 2 of |η2| and of max(F_L, F_R)
(``metrics.finish``); P₀ and F₀ are the same quantities for the baseline
design in the same contact mode, so the baseline scores J = 1 (without
penalties). The temperatures are fixed once, from the baseline in smooth mode:
τ_P = r · max|η2|, τ_F = r · max load, r = ``temperature`` (default 1 %).

Gradients are taken in forward mode (``jax.jacfwd``): a design has three
variables, whose tangents carried along one rollout compile in under a third
of a reverse pass's time (3.2–3.7 s against 13 s on the default case), run at
most 1.35 × longer (0.36–0.43 s against 0.32 s; benchmarks/RESULTS.md) and need
no stored trajectory at all (memory independent of the run length). ``jax.grad``
works too (the rollout is checkpointed step by step).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from optimize import design as dz
from optimize.constraints import CONSTRAINTS, violations
from sepjax._pytree import Tree, pytree_dataclass
from sepjax.integrate import rollout, simulate
from sepjax.keys import check
from sepjax.metrics import Metrics

DEFAULT_TEMPERATURE = 0.01
PENALTY = 1e3  # weight of the squared, normalised constraint violations


@pytree_dataclass
class Objective(Tree):
    """Weight w ∈ [0, 1] (1: pitch only), baseline P₀ [rad], F₀ [N], temperatures."""

    weight: float
    pitch_ref: float
    load_ref: float
    tau_pitch: float
    tau_load: float
    # The [design] limits' values (…, L) in LIMIT_KEYS' order, NaN where none is set:
    # data, so a run with limits and one without share their compiled programs.
    limit_values: object = None

    def __post_init__(self):
        if self.limit_values is None:  # no limit, for each weight
            rows = np.broadcast_to(limit_row({}), (*jnp.shape(self.weight), len(LIMIT_KEYS)))
            object.__setattr__(self, "limit_values", rows.copy())
        if isinstance(self.weight, jax.core.Tracer):
            return
        w = np.asarray(self.weight)
        check("weight", self.weight, bool(np.all((w >= 0) & (w <= 1))), "in [0, 1]")

    @property
    def temperature(self):
        return (self.tau_pitch, self.tau_load)

    def limits(self, i: int | None = None) -> dict:
        """{key: value} of the limits set (row ``i`` of a (K,)-batched Objective)."""
        row = np.asarray(self.limit_values, np.float64)
        row = row if i is None else row[i]
        return {k: float(v) for k, v in zip(LIMIT_KEYS, row) if not np.isnan(v)}


# Every [design] limit an Objective may carry, in CONSTRAINTS' order.
LIMIT_KEYS = tuple(CONSTRAINTS)


def limit_row(limits: dict) -> np.ndarray:
    """(L,) values in LIMIT_KEYS' order of ``limits`` {key: value}, NaN where unset."""
    return np.array([limits.get(k, np.nan) for k in LIMIT_KEYS], np.float64)


class Terms(NamedTuple):
    objective: jnp.ndarray  # J
    pitch_term: jnp.ndarray  # P/P₀ (unweighted)
    load_term: jnp.ndarray  # F/F₀ (unweighted)
    penalty: jnp.ndarray
    metrics: Metrics
    violation: jnp.ndarray  # the largest normalised [design] violation; −inf without limits


def with_mode(params, contact: str, relaxed_count: bool | None = None):
    """``contact`` ("smooth" or "hard") with exact 0/1 slots or the relaxed count
    (MODEL.md §8); the relaxed count by default in smooth mode (∂J/∂n exists).
    Built for the optimiser's gasket slots (``design.padded``)."""
    smooth = contact == "smooth"
    relaxed = smooth if relaxed_count is None else relaxed_count
    params = dz.padded(params)
    g = params.gaskets.replace(relaxed=relaxed)
    return params.replace(gaskets=g, sim=params.sim.replace(contact=contact))


def penalty(m: Metrics, d: dz.Design, params):
    """Grows with negative wall/lip clearance and with the n-th gasket past the exit
    (``score`` adds the [design] limits' squared normalised violations, also × PENALTY)."""
    l_e = params.natural_length
    short = jax.nn.relu(-m.min_clearance) / l_e
    over = jax.nn.relu(params.gaskets.first + (d.count - 1) * d.spacing - params.tube.length)
    return PENALTY * (short**2 + (over / params.tube.length) ** 2)


def terms(d: dz.Design, params, obj: Objective) -> Terms:
    """J and its parts for design ``d`` on ``params`` (pure; jit/vmap/jacfwd it)."""
    p = dz.apply(params, d)
    return score(rollout(p, temperature=obj.temperature).metrics, d, p, obj)


def score(m: Metrics, d: dz.Design, p, obj: Objective) -> Terms:
    """J and its parts from the metrics ``m`` of design ``d`` run on ``p``."""
    pitch, load = m.soft_pitch / obj.pitch_ref, m.soft_load / obj.load_ref
    pen = penalty(m, d, p)
    values = jnp.asarray(obj.limit_values)
    given = ~jnp.isnan(values)
    # An unset limit adds exactly 0 to the penalty and −inf to the worst violation.
    g = jnp.where(given, violations(m, LIMIT_KEYS, jnp.where(given, values, 0.0)), -jnp.inf)
    pen = pen + PENALTY * jnp.sum(jax.nn.relu(g) ** 2)
    worst = jnp.max(g)
    return Terms(combine(obj.weight, pitch, load, pen), pitch, load, pen, m, worst)


def combine(weight, pitch_term, load_term, penalty):
    """J = w · P/P₀ + (1 − w) · F/F₀ + penalties (MODEL.md §9); broadcasts."""
    return weight * pitch_term + (1 - weight) * load_term + penalty


def value_and_grad(d: dz.Design, params, obj: Objective):
    """(Terms, ∂J/∂design as a Design in physical units), forward mode."""

    def f(x):
        t = terms(dz.Design(*x), params, obj)
        return t.objective, t

    x = jnp.stack([d.stiffness, d.count, d.spacing])
    g, t = jax.jacfwd(f, has_aux=True)(x)
    return t, dz.Design(g[0], g[1], g[2])


def value_and_grad_z(z, count, bounds: dz.Bounds, params, obj: Objective):
    """(Terms, ∂J/∂z) in the optimiser's unconstrained coordinates z (2,) at a fixed count."""

    def f(z):
        t = terms(dz.from_unconstrained(z, count, bounds), params, obj)
        return t.objective, t

    g, t = jax.jacfwd(f, has_aux=True)(z)
    return t, g


value_and_grad_jit = jax.jit(value_and_grad)


def baseline(
    params,
    weight,
    *,
    temperature: float = DEFAULT_TEMPERATURE,
    contact="smooth",
    relaxed_count: bool | None = None,
):
    """The Objective normalised by ``params``' own design, in ``contact`` mode
    (``relaxed_count`` as in ``with_mode``).

    Temperatures come from the smooth-mode baseline, so smooth and hard J share
    them. Raises ValueError when the baseline has no stage 2 or goes non-finite.
    """
    check("temperature", temperature, 0 < temperature <= 1, "in (0, 1]")
    Objective(weight, 1.0, 1.0, 1.0, 1.0)  # checks the weight before a run
    d0 = dz.of_params(params)
    m = simulate(
        dz.apply(with_mode(params, "smooth", relaxed_count), d0), temperature=(1.0, 1.0)
    ).metrics
    if not (np.isfinite(m.nonfinite_time) is np.False_ or np.isnan(m.nonfinite_time)):
        raise ValueError("baseline design: the rollout went non-finite; check sim.dt")
    if not float(m.stage2_duration) > 0:
        raise ValueError("baseline design: no stage 2 within sim.duration (launch.time too late)")
    tau_p = temperature * max(float(m.pitch_sub), 1e-9)
    tau_f = temperature * max(float(m.peak_load), 1e-9)
    m = simulate(
        dz.apply(with_mode(params, contact, relaxed_count), d0), temperature=(tau_p, tau_f)
    ).metrics
    return Objective(weight, float(m.soft_pitch), float(m.soft_load), tau_p, tau_f)


def evaluate(d: dz.Design, params, obj: Objective) -> Terms:
    """J of one design (params decides the mode): its run by ``simulate`` (whose
    programs every run of the case shares), J and its parts from the metrics in one
    small program."""
    p = dz.apply(params, d)
    return _score_jit(simulate(p, temperature=obj.temperature).metrics, d, p, obj)


_score_jit = jax.jit(score)
