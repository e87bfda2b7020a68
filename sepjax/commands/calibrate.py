"""``sepjax calibrate``: fit unstated parameters to published or measured targets.

Bounded least squares through the differentiable simulator (MODEL.md §12):

1. every target and constraint names a *case* (config overrides, ``set``);
   the cases run as one vmapped batch;
2. a space-filling (Sobol) screen of the free parameters' box runs in hard
   mode, one vmapped call per block of points;
3. the best ``starts`` points are refined in smooth mode by scipy's
   trust-region-reflective least squares (bounded), with the residual
   Jacobian from forward-mode ``jax.jacfwd``;
4. a hard-mode finish (defect correction, ``hard_finish``) moves the best
   point in hard mode further: each outer step fits r_smooth(u) + (r_hard(u_k)
   − r_smooth(u_k)), the smooth model shifted to agree with hard contact at
   u_k, and keeps the step only if the hard cost falls. Its fixed point is a
   stationary point of the hard cost (to the smooth Jacobian's error), where
   the smooth refinement alone stops at the smooth optimum, which is biased
   against hard-mode (or measured) data;
5. the candidates are scored again in hard mode on the full run (without the
   ``search`` overrides), and the best by hard-mode cost is kept; fit.json says
   which phase produced it.

A free key's value replaces the config's; the derived defaults that depend
on it (MODEL.md §2: tube length, gasket spacing, UUV volume) are derived
again, ``tie`` keys follow it, and the trim is re-solved with ``hold``
keeping Table 2's thrust and elevator moment through ``uuv.cd[0]`` and
``uuv.cm[0]`` (``hold_trim``).

Size (about 900 lines): the targets file's parser and the fit's phases share the
``Spec`` and ``Problem`` types; each phase is a function of its own below.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import keypath
from sepjax import metrics as mx
from sepjax import trim as trim_mod
from sepjax.case import prepare
from sepjax.commands.common import config_args, out_args, out_dir
from sepjax.commands.reproduce import REGIONS, region_slices
from sepjax.config import (
    LIST,
    NUM,
    SCHEMA,
    TRIM_KEYS,
    Config,
    ConfigError,
    as_run,
    read_toml,
)
from sepjax.derived import DERIVED, derive
from sepjax.integrate import rollout
from sepjax.keypath import KeyPath
from sepjax.params import Params, common_slots

SCALARS = mx.SCALAR_OF
TRIM_METRICS = {"thrust": "trim_thrust_N", "elevator_moment": "trim_elevator_moment_Nm"}
HOLD_SIGMA = 0.005  # a held trim output's residual scale, relative to its value
TABLE3 = tuple(f"table3.{side}.{r}_mm" for side in mx.SIDES for r in REGIONS)
METRICS = tuple(SCALARS) + tuple(TRIM_METRICS.values()) + TABLE3
HOLD = {"thrust": "uuv.cd[0]", "elevator_moment": "uuv.cm[0]"}  # default coupled keys
TRIM_INDEX = {"thrust": 0, "elevator_moment": 1}
SPEC_KEYS = ("free", "tie", "hold", "search", "screen", "starts", "max_iterations", "seed")


@dataclasses.dataclass(frozen=True)
class Free:
    """A free parameter: ``section.key``, one list element ``key[i]``, or a factor ``key*``."""

    key: str
    low: float
    high: float

    @property
    def path(self) -> KeyPath:
        return KeyPath.parse(self.key)


@dataclasses.dataclass(frozen=True)
class Target:
    case: int
    metric: str
    value: float
    sigma: float


@dataclasses.dataclass(frozen=True)
class Side:
    """One side of a constraint: ``metric`` in case ``case``, or a constant ``value``."""

    case: int | None = None
    metric: str | None = None
    value: float | None = None

    def of(self, values, idx):
        return self.value if self.case is None else values[self.case, idx[self.metric]]

    def grad(self, jac, idx):
        return 0.0 if self.case is None else jac[self.case, idx[self.metric]]

    def describe(self, cases):
        return (
            {"value": self.value}
            if self.case is None
            else {"set": cases[self.case], "metric": self.metric}
        )


@dataclasses.dataclass(frozen=True)
class Constraint:
    """``greater`` must exceed ``than``: residual relu(than − greater)/sigma."""

    greater: Side
    than: Side
    sigma: float


@dataclasses.dataclass(frozen=True)
class Spec:
    free: tuple[Free, ...]
    tie: dict
    hold: dict
    search: dict
    cases: tuple[dict, ...]
    targets: tuple[Target, ...]
    constraints: tuple[Constraint, ...]
    screen: int = 64
    starts: int = 3
    max_iterations: int = 30
    seed: int = 0


def _err(where, what):
    raise ConfigError(f"{where}: {what}")


def _only(where, table, allowed, what="key"):
    """One line naming the first entry of ``table`` not in ``allowed``."""
    for k in table:
        if k not in allowed:
            _err(where, f"unknown {what} {k!r} (allowed: {', '.join(allowed)})")


def _number(where, v, positive=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _err(where, f"{v!r} must be a finite number")
    if positive and not v > 0:
        _err(where, f"{v!r} must be > 0")
    return float(v)


def _check_key(where, key, *, element_ok):
    k = KeyPath.parse(key)
    if k is None:
        _err(where, f"{key!r} must be section.key (or section.key[i], section.key* for a list)")
    section, name = k.section, k.name
    element = k.index is not None or k.factor
    kind = SCHEMA.get(section, {}).get(name)
    if kind is None or section in ("sim", "sepjax"):
        _err(
            where,
            f"{key!r} is not a numeric config key of [env], [uuv], [sub], [tube], "
            "[gaskets] or [launch]",
        )
    if kind == LIST and not (element_ok and element):
        _err(
            where,
            f"{key!r} is a list: name one element, {section}.{name}[i], or a factor "
            f"on all of it, {section}.{name}*",
        )
    if kind == NUM and element:
        _err(where, f"{key!r}: {section}.{name} is a number, not a list")
    if kind not in (NUM, LIST):
        _err(where, f"{key!r} is not a real-valued key (it is {kind})")
    return key


def _case(table, where, cases):
    if not isinstance(table, dict):
        _err(where, 'must be a table of config overrides, e.g. { "gaskets.count" = 20 }')
    for k in table:
        if not isinstance(k, str) or "." not in k:
            _err(where, f"{k!r} must be section.key")
    key = json.dumps(table, sort_keys=True)
    for i, c in enumerate(cases):
        if json.dumps(c, sort_keys=True) == key:
            return i
    cases.append(dict(table))
    return len(cases) - 1


def parse(tree: dict, source="targets") -> Spec:
    """A ``Spec`` from the TOML tree; ``ConfigError`` with one line naming what is wrong."""
    for k in tree:
        if k not in ("calibrate", "target", "constraint"):
            _err(
                source, f"unknown section [{k}] (allowed: [calibrate], [[target]], [[constraint]])"
            )
    cal = tree.get("calibrate")
    if not isinstance(cal, dict):
        _err(source, 'needs a [calibrate] table with free = { "section.key" = [low, high] }')
    _only(f"{source} [calibrate]", cal, SPEC_KEYS)
    free_t = cal.get("free")
    if not isinstance(free_t, dict) or not free_t:
        _err(f"{source} calibrate.free", "must name at least one key = [low, high]")
    free = []
    for key, b in free_t.items():
        where = f"{source} calibrate.free.{key}"
        _check_key(where, key, element_ok=True)
        if not (isinstance(b, list) and len(b) == 2):
            _err(where, f"{b!r} must be [low, high]")
        lo, hi = (_number(where, x) for x in b)
        if not lo < hi:
            _err(where, f"[{lo:g}, {hi:g}] must have low < high")
        free.append(Free(key, lo, hi))
    names = {f.key for f in free}
    tie = {}
    for key, v in cal.get("tie", {}).items():
        where = f"{source} calibrate.tie.{key}"
        _check_key(where, key, element_ok=False)
        if not (isinstance(v, list) and len(v) == 2 and isinstance(v[0], str)):
            _err(where, f'{v!r} must be ["section.key", offset]: key = that key + offset')
        if v[0] not in names:
            _err(where, f"{v[0]!r} must be one of the free keys ({', '.join(sorted(names))})")
        if key in names:
            _err(where, "a tied key cannot be free too")
        tie[key] = (v[0], _number(where, v[1]))
    hold = {}
    for k, v in cal.get("hold", {}).items():
        where = f"{source} calibrate.hold.{k}"
        if k not in HOLD:
            _err(where, "unknown trim output (allowed: thrust, elevator_moment)")
        low, high = -math.inf, math.inf
        if isinstance(v, list):
            if len(v) not in (2, 4) or not isinstance(v[1], str):
                _err(where, f'{v!r} must be a number or [number, "section.key"(, low, high)]')
            value, by = v[:2]
            if len(v) == 4:
                low, high = (_number(where, x) for x in v[2:])
        else:
            value, by = v, HOLD[k]
        _check_key(where, by, element_ok=True)
        if by in names or by in tie:
            _err(where, f"{by!r} is free or tied; hold the trim with another key")
        hold[k] = (_number(where, value), by, low, high)
    search = cal.get("search", {})
    if not isinstance(search, dict):
        _err(f"{source} calibrate.search", "must be a table of config overrides")
    opts = {}
    for k, lo in (("screen", 1), ("starts", 1), ("max_iterations", 1), ("seed", 0)):
        if k in cal:
            v = cal[k]
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                _err(f"{source} calibrate.{k}", f"{v!r} must be an integer >= {lo}")
            opts[k] = v
    cases: list[dict] = []
    targets = []
    for i, t in enumerate(tree.get("target", [])):
        where = f"{source} target {i + 1}"
        _only(where, t, ("set", "metric", "value", "sigma"))
        metric = t.get("metric")
        if metric not in METRICS:
            _err(where, f"metric = {metric!r} must be one of {', '.join(METRICS)}")
        if "value" not in t:
            _err(where, "needs value = the number to fit")
        targets.append(
            Target(
                _case(t.get("set", {}), where, cases),
                metric,
                _number(f"{where} value", t["value"]),
                _number(f"{where} sigma", t.get("sigma", 1.0), positive=True),
            )
        )
    constraints = []
    for i, c in enumerate(tree.get("constraint", [])):
        where = f"{source} constraint {i + 1}"
        _only(where, c, ("metric", "greater", "than", "sigma"))
        if "greater" not in c or "than" not in c:
            _err(where, "needs greater = {overrides} and than = {overrides}")
        sides = []
        for side in ("greater", "than"):
            t = c[side]
            if isinstance(t, (int, float)) and not isinstance(t, bool):
                sides.append(Side(value=_number(f"{where} {side}", t)))
                continue
            # { set = {...}, metric = "..." } or plain overrides with the common metric
            if isinstance(t, dict) and t and set(t) <= {"set", "metric"}:
                overrides, metric = t.get("set", {}), t.get("metric", c.get("metric"))
            else:
                overrides, metric = t, c.get("metric")
            if metric not in METRICS:
                _err(f"{where} {side}", f"metric = {metric!r} must be one of {', '.join(METRICS)}")
            sides.append(Side(_case(overrides, f"{where} {side}", cases), metric))
        if sides[0].case is None and sides[1].case is None:
            _err(where, "compares two numbers; one side must name a metric")
        sigma = _number(f"{where} sigma", c.get("sigma", 1.0), positive=True)
        constraints.append(Constraint(sides[0], sides[1], sigma))
    if not targets:
        _err(source, "needs at least one [[target]]")
    # A held trim output is a target too: it misses only where its key hits a bound.
    targets += [
        Target(targets[0].case, TRIM_METRICS[k], v[0], HOLD_SIGMA * max(abs(v[0]), 1.0))
        for k, v in hold.items()
    ]
    return Spec(
        tuple(free),
        tie,
        hold,
        dict(search),
        tuple(cases),
        tuple(targets),
        tuple(constraints),
        **opts,
    )


def load(path) -> Spec:
    return parse(read_toml(path, "targets file"), str(path))


# --- the model: free values -> metrics of every case ---------------------------------------


def _section_values(overrides: dict) -> dict:
    out: dict = {}
    for key, v in overrides.items():
        section, name = key.split(".", 1)
        out.setdefault(section, {})[name] = v
    return out


def case_params(cfg: Config, spec: Spec, *, search: bool, contact: str):
    """Concrete, trimmed Params of every case (built for the largest gasket count
    among them, ``params.common_slots``), and the derived keys to recompute."""
    out, derived = [], None
    for i, case in enumerate(spec.cases):
        c = cfg.with_values(**_section_values({**(spec.search if search else {}), **case}))
        c = c.with_values(sim={"contact": contact})
        try:
            p, _ = prepare(c)
        except ConfigError as e:
            raise ConfigError(f"case {i + 1} ({case}): {e}") from None
        d = c.derived_keys
        if derived is not None and d != derived:
            raise ConfigError(
                f"case {i + 1} ({case}): sets a derived key ({set(derived) ^ set(d)}) "
                "that the other cases derive; give it in every case or in none"
            )
        derived = d
        out.append(p)
    return common_slots(out), derived


def region_masks(params_list):
    """(cases, 3, N_max) averaging weights of the Table 3 thirds (``reproduce.region_slices``)."""
    out = []
    for p in params_list:
        n = int(round(float(p.gaskets.count)))
        rows = np.zeros((3, p.gaskets.max_count))
        for row, r in zip(rows, region_slices(n)):
            row[r] = 1.0 / (r.stop - r.start)
        out.append(rows)
    return np.asarray(out, np.float64)


def apply_free(params, spec: Spec, x, derived, retrim=True):
    """``params`` with the free values ``x`` (physical units), ties, derived keys and trim."""
    for f, v in zip(spec.free, x):
        params = _set(params, f, v)
    for key, (src, offset) in spec.tie.items():
        params = _set(params, Free(key, 0, 1), _get(params, Free(src, 0, 1)) + offset)
    params = params.replace(**derive(params, derived))
    if retrim:
        params = hold_trim(params, spec.hold)
    return params


def hold_trim(params, hold: dict, rounds: int = 2):
    """Trimmed ``params`` whose trim needs the held T [N] and M_δe [N m] (traceable).

    Each held output re-solves its coupled key by Newton steps on the trim
    solution, the derivative from ``jax.jvp``: the elevator moment is affine
    in cm[0] and in tube.x at fixed α, so one step is exact there. The key
    stays in its [low, high]; where the held value needs more, the trim
    misses it and the hold's own residual (``parse``) says by how much.
    """
    for _ in range(rounds if hold else 0):
        for out, (value, by, low, high) in hold.items():
            f = Free(by, 0.0, 1.0)

            def trimmed(c, f=f, out=out, params=params):
                return trim_mod.newton(_set(params, f, c))[0][TRIM_INDEX[out]]

            c0 = _get(params, f)
            y, dy = jax.jvp(trimmed, (c0,), (jnp.ones_like(c0),))
            step = jnp.where(dy != 0, (y - value) / jnp.where(dy != 0, dy, 1.0), 0.0)
            params = _set(params, f, jnp.clip(c0 - step, low, high))
    return keypath.retrim(params)


def _get(params, f: Free):
    return keypath.get(params, f.path)


def _set(params, f: Free, value):
    return keypath.put(params, f.path, value)


def metric_vector(m: mx.Metrics, params, masks):
    """Every METRICS value of one run, shape (len(METRICS),)."""
    scal = [fn(m) for fn in SCALARS.values()] + [params.uuv.thrust, params.uuv.elevator_moment]
    regions = [masks @ (1e3 * m.max_comp_left), masks @ (1e3 * m.max_comp_right)]
    return jnp.concatenate([jnp.stack(scal), *regions])


def make_model(spec: Spec, cases_batched, masks, derived, retrim):
    """f(x) -> (cases, len(METRICS)) for physical free values x; vmapped over the cases."""

    def one(p, mask, x):
        p = apply_free(p, spec, x, derived, retrim)
        # Unrolled under jacfwd too: the stage loop ran calibration/paper.toml in
        # 4:28 against 6:28, but its Jacobian (condition number 2.8e16) carried the
        # loop's rounding into the fitted values at 1e-9 (benchmarks/RESULTS.md).
        return metric_vector(rollout(p, unroll=True).metrics, p, mask)

    def model(x):
        return jax.vmap(one, in_axes=(0, 0, None))(cases_batched, masks, x)

    return model


def residuals(spec: Spec, values, jacobian=None):
    """Residuals from the (cases, METRICS) table: targets, then constraints (numpy).

    With ``jacobian`` (cases, METRICS, k), also their Jacobian (residuals, k).
    """
    idx = {k: i for i, k in enumerate(METRICS)}
    values = np.asarray(values)
    r = [(values[t.case, idx[t.metric]] - t.value) / t.sigma for t in spec.targets]
    gap = [c.than.of(values, idx) - c.greater.of(values, idx) for c in spec.constraints]
    r += [max(g, 0.0) / c.sigma for g, c in zip(gap, spec.constraints)]
    r = np.asarray(r)
    if jacobian is None:
        return r
    jac = np.asarray(jacobian)
    rows = [jac[t.case, idx[t.metric]] / t.sigma for t in spec.targets]
    rows += [
        (g > 0) * (c.than.grad(jac, idx) - c.greater.grad(jac, idx)) / c.sigma
        + np.zeros(jac.shape[-1])
        for g, c in zip(gap, spec.constraints)
    ]
    return r, np.stack(rows)


# --- the fit ---------------------------------------------------------------------------------


class Problem:
    """The compiled pieces of one calibration, in unit coordinates u ∈ [0, 1]^k."""

    def __init__(self, cfg: Config, spec: Spec, *, search: bool, contact: str):
        from sepjax import batch

        plist, derived = case_params(cfg, spec, search=search, contact=contact)
        self.spec, self.params = spec, plist
        self.cases = batch.stack(plist)
        self.masks = jnp.asarray(region_masks(plist))
        self.low = np.array([f.low for f in spec.free])
        self.span = np.array([f.high - f.low for f in spec.free])
        self.retrim = cfg.needs_trim
        if spec.hold and not self.retrim:
            raise ConfigError(
                "calibrate.hold: needs the trim solved (uuv.alpha, uuv.thrust and "
                'uuv.elevator_moment "trim", the default)'
            )
        model = make_model(spec, self.cases, self.masks, derived, self.retrim)
        low, span = jnp.asarray(self.low), jnp.asarray(self.span)

        def values(u):
            return model(low + span * u)

        def values_and_jacobian(u):
            def both(v):
                m = values(v)
                return m, m

            jac, m = jax.jacfwd(both, has_aux=True)(u)
            return m, jac

        self.values = jax.jit(values)
        self.batch_values = jax.jit(jax.vmap(values))
        self.values_and_jacobian = jax.jit(values_and_jacobian)
        self.derived = derived

    def residual(self, u):
        return residuals(self.spec, self.values(jnp.asarray(u)))

    def residual_and_jacobian(self, u):
        return residuals(self.spec, *self.values_and_jacobian(jnp.asarray(u)))

    def batch_residuals(self, us, block: int):
        """Residuals of every row of ``us`` (n, k), in padded blocks of ``block`` points."""
        out = []
        for lo in range(0, len(us), block):
            part = us[lo : lo + block]
            pad = np.concatenate([part, np.repeat(part[-1:], block - len(part), 0)])
            vals = np.asarray(self.batch_values(jnp.asarray(pad)))[: len(part)]
            out += [residuals(self.spec, v) for v in vals]
            yield lo + len(part), out

    def physical(self, u):
        return self.low + self.span * np.asarray(u)


def _logger(progress: bool):
    """Progress lines on stderr, stamped with the seconds since this call; or silence."""
    if not progress:
        return lambda msg: None
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"calibrate [{time.perf_counter() - t0:6.1f} s]: {msg}", file=sys.stderr, flush=True)

    return log


@dataclasses.dataclass(frozen=True)
class Calibration:
    """A finished fit: ``record`` is fit.json's contents; ``params`` the fitted Params
    (the full run, hard contact), from which calibrated.toml is written."""

    record: dict
    params: Params


def screen_points(spec: Spec):
    from scipy.stats import qmc

    k = len(spec.free)
    sampler = qmc.Sobol(k, scramble=True, seed=spec.seed)
    return np.clip(sampler.random(spec.screen), 0.0, 1.0)


def cost(r):
    r = np.asarray(r)
    return float(0.5 * np.sum(np.where(np.isfinite(r), r, 1e12) ** 2))


# The hard finish stops after this many outer steps, when a step lowers the hard
# cost by less than FINISH_RTOL of it, or when the cost (residuals in units of
# their σ) is below FINISH_ATOL: residuals of 1e-6 σ.
FINISH_STEPS = 8
FINISH_RTOL = 1e-4
FINISH_ATOL = 1e-12


def hard_finish(u0, r0, hard_residual, smooth_residual_and_jacobian, max_nfev: int, log):
    """Defect correction from ``u0``, whose hard residuals are ``r0``: (u, hard cost,
    [hard cost after each accepted step]). ``hard_residual(u)`` is the hard-mode
    residual vector; the smooth model
    is shifted by d = r_hard(u_k) − r_smooth(u_k) and refitted from u_k by bounded
    trust-region least squares with its Jacobian. A step that does not lower the
    hard cost is halved once, then the finish stops."""
    from scipy.optimize import least_squares

    u, r_h = np.asarray(u0, np.float64), np.asarray(r0)
    c = cost(r_h)
    history = [c]
    for k in range(FINISH_STEPS):
        r_s = smooth_residual_and_jacobian(u)[0]
        d = np.where(np.isfinite(r_h) & np.isfinite(r_s), r_h - r_s, 0.0)

        def fun(v, d=d):
            r = smooth_residual_and_jacobian(v)[0] + d
            return np.where(np.isfinite(r), r, 1e6)

        def jac(v):
            j = smooth_residual_and_jacobian(v)[1]
            return np.where(np.isfinite(j), j, 0.0)

        sol = least_squares(
            fun,
            u,
            jac=jac,
            bounds=(0.0, 1.0),
            method="trf",
            max_nfev=max_nfev,
            xtol=1e-8,
            ftol=1e-8,
            gtol=1e-10,
        )
        trial = sol.x
        for _ in range(2):  # the full step, then half of it
            r_t = hard_residual(trial)
            if cost(r_t) < c:
                break
            trial = 0.5 * (u + trial)
        else:
            log(f"hard finish: step {k + 1} does not lower the hard cost {c:.6g}; stopping")
            break
        gain = c - cost(r_t)
        u, r_h, c = trial, r_t, cost(r_t)
        history.append(c)
        log(f"hard finish: step {k + 1}, hard cost {c:.6g}")
        if gain < FINISH_RTOL * c or c < FINISH_ATOL:
            break
    return u, c, history


def run(cfg: Config, spec: Spec, *, progress: bool = True, block: int = 16) -> Calibration:
    """Screen, refine, finish in hard contact and verify on the full run."""
    from scipy.optimize import least_squares

    log = _logger(progress)
    t_start = time.perf_counter()
    problems: dict = {}

    def problem(search, contact):
        key = (search and bool(spec.search), contact)
        if key not in problems:
            problems[key] = Problem(cfg, spec, search=search, contact=contact)
        return problems[key]

    hard = problem(True, "hard")
    smooth = problem(True, "smooth")
    pts = screen_points(spec)
    for done, rs in hard.batch_residuals(pts, block):
        costs = [cost(r) for r in rs]
        log(f"screen {done}/{len(pts)} in hard mode, best cost {min(costs):.4g}")
    order = np.argsort(costs)[: spec.starts]
    refined = []
    # Residual and Jacobian come from one program: trf asks for the Jacobian at
    # nearly every point it evaluates, and a second, residual-only program would
    # cost a compilation (about 7 s on the test case) to save a few tangents.
    last: dict = {}

    def both(u):
        """(metric values, residuals, their Jacobian) at u, from the one program."""
        key = np.asarray(u, np.float64).tobytes()
        if key not in last:
            last.clear()
            values, jac = smooth.values_and_jacobian(jnp.asarray(u))
            last[key] = (np.asarray(values), *residuals(spec, values, jac))
        return last[key]

    for si, i in enumerate(order):
        state = {"n": 0}

        def fun(u, si=si, state=state):
            state["n"] += 1
            r = both(u)[1]
            log(
                f"start {si + 1}/{len(order)}, evaluation {state['n']}: cost {cost(r):.4g} (smooth)"
            )
            return np.where(np.isfinite(r), r, 1e6)

        def jac(u):
            j = both(u)[2]
            return np.where(np.isfinite(j), j, 0.0)

        sol = least_squares(
            fun,
            pts[i],
            jac=jac,
            bounds=(0.0, 1.0),
            method="trf",
            max_nfev=spec.max_iterations,
            xtol=1e-6,
            ftol=1e-6,
            gtol=1e-8,
        )
        refined.append(
            {
                "start": pts[i],
                "u": sol.x,
                "smooth_cost": cost(sol.fun),
                "screen_cost": costs[i],
                "evaluations": state["n"],
            }
        )

    # The hard finish from the best point so far by hard cost (search run).
    def hard_residual(u):
        *_, (_, rs) = hard.batch_residuals(np.asarray(u, np.float64)[None], block)
        return np.asarray(rs[0])

    def smooth_rj(u):
        return both(u)[1:]

    seeds = [r["u"] for r in refined] + [pts[order[0]]]
    *_, (_, seed_rs) = hard.batch_residuals(np.stack(seeds), block)  # one batched call
    seed_costs = [cost(r) for r in seed_rs]
    seed = int(np.argmin(seed_costs))
    u_fin, c_fin, finish_history = hard_finish(
        seeds[seed], seed_rs[seed], hard_residual, smooth_rj, spec.max_iterations, log
    )
    # Score on the full run, hard mode, and keep the best.
    full_hard = problem(False, "hard")
    phases = [f"start {i + 1} refined in smooth contact" for i in range(len(refined))]
    phases += ["screen point", "hard finish"]
    cand = np.stack(seeds + [u_fin])
    *_, (_, rs) = full_hard.batch_residuals(cand, block)
    hard_costs = [cost(r) for r in rs]
    best = int(np.argmin(hard_costs))
    u = cand[best]
    log(f"best: {phases[best]}, hard-mode cost {hard_costs[best]:.4g} on the full run")
    full_smooth = problem(False, "smooth")
    v_hard = np.asarray(full_hard.batch_values(jnp.asarray(np.repeat(u[None], block, 0))))[0]
    if full_smooth is smooth:  # no [calibrate.search]: the compiled Jacobian serves
        v_smooth = both(u)[0]
    else:
        v_smooth = np.asarray(full_smooth.values(jnp.asarray(u)))
    r_hard, r_smooth = residuals(spec, v_hard), residuals(spec, v_smooth)
    jac = both(u)[2]
    sv = np.linalg.svd(jac, compute_uv=False) if np.all(np.isfinite(jac)) else np.array([np.nan])
    x = full_hard.physical(u)
    fitted = jax.tree_util.tree_map(
        np.asarray, apply_free(full_hard.params[0], spec, x, full_hard.derived, full_hard.retrim)
    )
    idx = {k: i for i, k in enumerate(METRICS)}
    result = {
        "params": {f.key: float(v) for f, v in zip(spec.free, x)},
        "tied": {k: float(_get(fitted, Free(k, 0, 1))) for k in spec.tie},
        "held": {h[1]: float(_get(fitted, Free(h[1], 0, 1))) for h in spec.hold.values()},
        "trim": {
            "thrust_N": float(fitted.uuv.thrust),
            "elevator_moment_Nm": float(fitted.uuv.elevator_moment),
            "alpha_deg": math.degrees(float(fitted.uuv.alpha)),
        },
        "bounds": {f.key: [f.low, f.high] for f in spec.free},
        "active_bounds": [f.key for f, ui in zip(spec.free, u) if ui < 1e-6 or ui > 1 - 1e-6],
        "targets": [
            {
                "set": spec.cases[t.case],
                "metric": t.metric,
                "value": t.value,
                "sigma": t.sigma,
                "smooth": float(v_smooth[t.case, idx[t.metric]]),
                "hard": float(v_hard[t.case, idx[t.metric]]),
                "residual_smooth": float(r_smooth[j]),
                "residual_hard": float(r_hard[j]),
            }
            for j, t in enumerate(spec.targets)
        ],
        "constraints": [
            {
                "greater": c.greater.describe(spec.cases),
                "than": c.than.describe(spec.cases),
                "hard": [float(c.greater.of(v_hard, idx)), float(c.than.of(v_hard, idx))],
                "holds_hard": bool(c.greater.of(v_hard, idx) > c.than.of(v_hard, idx)),
                "residual_hard": float(r_hard[len(spec.targets) + j]),
            }
            for j, c in enumerate(spec.constraints)
        ],
        "cost_hard": cost(r_hard),
        "cost_smooth": cost(r_smooth),
        "jacobian_condition_number": float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf,
        "jacobian_units": "residuals per unit of each free parameter's range (high - low)",
        "jacobian_column_norms": {
            f.key: float(v) for f, v in zip(spec.free, np.linalg.norm(jac, axis=0))
        },
        "starts": [
            {
                "start": dict(
                    zip([f.key for f in spec.free], map(float, hard.physical(r["start"])))
                ),
                "fitted": dict(zip([f.key for f in spec.free], map(float, hard.physical(r["u"])))),
                "screen_cost_hard": r["screen_cost"],
                "smooth_cost": r["smooth_cost"],
                "hard_cost_full_run": hard_costs[i],
                "evaluations": r["evaluations"],
            }
            for i, r in enumerate(refined)
        ],
        "screen": {"points": int(spec.screen), "best_cost_hard": float(min(costs))},
        "result_phase": phases[best],
        "phases": {
            "screen_best_cost_hard": float(min(costs)),
            "smooth_refinement_best_cost_hard": float(
                min(seed_costs[: len(refined)], default=math.nan)
            ),
            "hard_finish": {
                "from": phases[seed],
                "cost_hard_start": finish_history[0],
                "cost_hard": c_fin,
                "steps": len(finish_history) - 1,
                "cost_hard_after_each_step": finish_history[1:],
                "fitted": dict(zip([f.key for f in spec.free], map(float, hard.physical(u_fin)))),
            },
            "cost_hard_full_run": {p: float(c) for p, c in zip(phases, hard_costs)},
        },
        "seconds": time.perf_counter() - t_start,
    }
    return Calibration(result, fitted)


def calibrated_values(cfg: Config, spec: Spec, fitted) -> dict:
    """The full config as run, with the fitted, tied and held keys from ``fitted``.

    Every key is written except the derived defaults the config leaves to be
    derived and a solved trim (kept "trim"), so that sweeps over the
    calibrated config derive and trim again per point.
    """
    base, _ = prepare(cfg)
    tree = as_run(base)
    run = as_run(fitted)
    keys = [(f.path.section, f.path.name) for f in spec.free] + [
        tuple(k.split(".")) for k in spec.tie
    ]
    keys += [(KeyPath.parse(h[1]).section, KeyPath.parse(h[1]).name) for h in spec.hold.values()]
    for section, name in keys:
        tree[section][name] = run[section][name]
    for key in DERIVED:
        section, name = key.split(".")
        if cfg.get(section, name) is None:
            del tree[section][name]
    if cfg.needs_trim:
        tree["uuv"].update({k: "trim" for k in TRIM_KEYS})
    tree.pop("sepjax", None)
    return tree


def write(out: Path, cfg: Config, spec: Spec, c: Calibration, *, plots: bool = True) -> None:
    """fit.json, calibrated.toml and (``plots``) fit.png in ``out``."""
    import tomli_w

    from sepjax.output.files import write_record, write_text

    out.mkdir(parents=True, exist_ok=True)
    write_record(out / "fit.json", c.record)
    header = "# sepjax calibrate: the config with the fitted parameters (see fit.json)\n"
    write_text(
        out / "calibrated.toml", header + tomli_w.dumps(calibrated_values(cfg, spec, c.params))
    )
    if plots:
        from sepjax.output import plots as pl

        pl.calibration(out / "fit.png", c.record)


def report(c: Calibration, out: Path) -> str:
    """The console lines of a written fit: each target and constraint in hard contact."""
    r = c.record
    lines = [
        f"  {t['metric']:<26s} {t['set']}: target {t['value']:.4g}, fit {t['hard']:.4g} (hard)"
        for t in r["targets"]
    ]
    for k in r["constraints"]:
        g, t = (" ".join(str(v) for v in side.values()) for side in (k["greater"], k["than"]))
        lines.append(f"  {g} > {t}: {'holds' if k['holds_hard'] else 'does not hold'}")
    lines.append("  " + ", ".join(f"{k} = {v:.5g}" for k, v in r["params"].items()))
    if r["active_bounds"]:
        lines.append(f"  at a bound: {', '.join(r['active_bounds'])}")
    lines.append(f"wrote {out}/ (fit.json, calibrated.toml, fit.png)")
    return "\n".join(lines)


def add_parser(sub) -> None:
    ca = sub.add_parser(
        "calibrate",
        help="fit unstated parameters to target metrics (MODEL.md §12)",
        description="Bounded least squares through the simulator: a hard-mode screen of the "
        "free parameters' box, smooth-mode refinement of the best points with forward-mode "
        "Jacobians, hard-mode verification on the full run. Writes fit.json, calibrated.toml "
        "and fit.png. The targets file format is in the README and MODEL.md §12.",
    )
    ca.add_argument("targets", type=Path, help="TOML file with [calibrate] and [[target]] tables")
    config_args(ca)
    out_args(ca, plots="skip fit.png")
    ca.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    spec = load(args.targets)
    cfg = Config.load(args.config, args.overrides)
    case_params(cfg, spec, search=False, contact="hard")  # bad input fails here
    out = out_dir(args.out, args.force)
    c = run(cfg, spec)
    write(out, cfg, spec, c, plots=not args.no_plots)
    print(report(c, out))
    return 0
