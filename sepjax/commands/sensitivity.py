"""``sepjax sensitivity``: every summary metric's derivative with respect to every
numeric config key (MODEL.md §13).

One forward-mode pass (``jax.jacfwd``: one tangent per key, all carried
along one smooth-mode rollout) differentiates the eight scalar metrics of
MODEL.md §9. A key changes the way a config file would change it: the
derived defaults that depend on it are derived again and the trim is
re-solved, its derivative taken by the implicit function theorem
(``trim.newton``), not through the Newton iterations.

Each derivative is reported as an elasticity ∂ ln m / ∂ ln p, or, where the
key's value is zero or an angle, per unit of the key: ∂ ln m / ∂p (per degree
for an angle).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import keypath
from sepjax import metrics as mx
from sepjax.case import prepare
from sepjax.commands.common import config_args, out_args, out_dir
from sepjax.config import KEYS, Config
from sepjax.derived import DERIVED, DERIVED_FROM
from sepjax.integrate import rollout
from sepjax.keypath import KeyPath
from sepjax.keys import LIST, NUM, TRIM
from sepjax.params import with_contact

# Integration settings are numerics, not the launch: no sensitivities to them.
SKIPPED_SECTIONS = ("sim", "sepjax")
ELASTICITY, PER_UNIT = "elasticity", "per_unit"


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A numeric config key and its value as run (config units)."""

    path: KeyPath
    value: float
    unit: str
    derived: bool  # a derived default: its change reaches the keys derived from it

    @property
    def kind(self) -> str:
        return PER_UNIT if (self.value == 0.0 or self.path.degrees) else ELASTICITY

    @property
    def label(self) -> str:
        text = str(self.path)
        if self.kind != ELASTICITY:
            text += f" (per {'deg' if self.path.degrees else self.unit or 'unit'})"
        if self.derived:
            text += f"\n(derived from {', '.join(self.derived_from)})"
        return text

    @property
    def derived_from(self) -> tuple[str, ...]:
        """The keys a derived default follows (derived.DERIVED_FROM); () for a set key."""
        return DERIVED_FROM[self.path.key] if self.derived else ()


def parameters(cfg: Config, params) -> list[Parameter]:
    """Every real-valued key of ``cfg``'s sections but [sim], list elements one by one;
    the trim keys only where they are given as numbers (else the trim solves them)."""
    out = []
    for section, table in KEYS.items():
        if section in SKIPPED_SECTIONS:
            continue
        for name, k in table.items():
            if k.kind == TRIM and cfg.needs_trim or k.kind not in (NUM, LIST, TRIM):
                continue
            if not hasattr(getattr(params, section), name):
                continue
            path = KeyPath(section, name)
            if keypath.get(params, path) is None:  # an optional key not set (a graded layout's)
                continue
            value = np.asarray(keypath.get(params, path), np.float64)
            derived = path.key in DERIVED and cfg.get(section, name) is None
            if k.kind == LIST or value.ndim > 0:  # a list, or a per-gasket profile
                for i, v in enumerate(value.ravel()):
                    out.append(Parameter(KeyPath(section, name, i), float(v), k.unit, False))
            else:
                out.append(Parameter(path, float(value), k.unit, derived))
    return out


def smooth_case(cfg: Config):
    """The config's trimmed Params in smooth contact with exact 0/1 slots, and
    the derived keys it computes."""
    params, _ = prepare(cfg.with_values(sim={"contact": "smooth"}))
    derived = cfg.derived_keys
    return params, derived


def metric_function(params, plist, derived, retrim: bool):
    """f(x) -> (the (len(mx.SCALARS),) metrics, Metrics) with every key of ``plist`` at x."""

    def f(x):
        q, offsets = params, {}
        for p, xi in zip(plist, x):
            if p.derived:
                offsets[p.path.key] = xi - p.value
            else:
                q = keypath.put(q, p.path, xi)
        q = keypath.rederive(q, derived, offsets)
        if retrim:
            q = keypath.retrim(q)
        m = rollout(q).metrics
        return jnp.stack([mx.SCALAR_OF[k](m) for k in mx.SCALARS]), m

    return f


@functools.partial(jax.jit, static_argnames=("plist", "derived", "retrim"))
def values_and_jacobian(params, *, plist, derived, retrim):
    """(metrics (M,), ∂metric/∂key (M, P), Metrics) at the keys' values, one program
    per key list (module level, so a second call with the same keys compiles nothing)."""
    f = metric_function(params, plist, derived, retrim)

    def both(x):
        v, m = f(x)
        return v, (v, m)

    jac, (values, m) = jax.jacfwd(both, has_aux=True)(jnp.asarray([p.value for p in plist]))
    return values, jac, m


def jacobian(cfg: Config):
    """(plist, metric values (M,), ∂metric/∂key (M, P), status code, params)."""
    params, derived = smooth_case(cfg)
    plist = tuple(parameters(cfg, params))
    values, jac, m = values_and_jacobian(
        params, plist=plist, derived=derived, retrim=cfg.needs_trim
    )
    return plist, np.asarray(values), np.asarray(jac), int(mx.status(m)), params


def elasticities(plist, values, jac):
    """(M, P) ∂ ln m/∂ ln p, or ∂ ln m/∂p (per degree for an angle) where p is 0 or an
    angle; NaN where the metric is zero or not finite."""
    values = np.asarray(values)[:, None]
    scale = np.array([1.0 if p.kind == PER_UNIT else p.value for p in plist])[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        e = jac * scale / values
    return np.where(np.isfinite(values) & (values != 0), e, np.nan)


def hard_values(params) -> np.ndarray:
    """The (M,) scalar metrics of ``params`` run in hard contact (the reference)."""
    from sepjax.integrate import simulate

    hard = with_contact(params, "hard")
    m = simulate(hard).metrics
    return np.array([float(mx.SCALAR_OF[k](m)) for k in mx.SCALARS])


@dataclasses.dataclass(frozen=True)
class Sensitivity:
    """``record`` is sensitivity.json's contents; ``parameters`` the ``Parameter`` of
    each key, in the record's order (their labels and kinds for tables and figures)."""

    record: dict
    parameters: tuple


def run(cfg: Config) -> Sensitivity:
    """Smooth-mode values and derivatives of ``cfg``'s metrics, each metric's hard-mode
    value beside its smooth one."""
    t0 = time.perf_counter()
    plist, values, jac, status, params = jacobian(cfg)
    e = elasticities(plist, values, jac)
    hard = hard_values(params)

    def num(v):
        v = float(v)
        return v if math.isfinite(v) else None

    record = {
        "contact": "smooth",
        "status": mx.STATUS[status],
        "metrics": {
            k: {
                "value": num(v),
                "hard_value": num(h),
                "smooth_vs_hard": mx.relative_difference(float(v), float(h)),
                "unit": mx.SCALAR_LABELS[k][1],
                "label": mx.SCALAR_LABELS[k][0],
            }
            for k, v, h in zip(mx.SCALARS, values, hard)
        },
        "parameters": {
            str(p.path): {
                "value": p.value,
                "unit": p.unit,
                "kind": p.kind,
                "derived": p.derived,
                "derived_from": list(p.derived_from),
            }
            for p in plist
        },
        "derivative": {
            k: {str(p.path): num(jac[i, j]) for j, p in enumerate(plist)}
            for i, k in enumerate(mx.SCALARS)
        },
        "elasticity": {
            k: {str(p.path): num(e[i, j]) for j, p in enumerate(plist)}
            for i, k in enumerate(mx.SCALARS)
        },
        "seconds": time.perf_counter() - t0,
    }
    return Sensitivity(record, tuple(plist))


def top(
    result: Sensitivity, metric: str, n: int = 10, *, derived: bool = False
) -> list[tuple[str, float]]:
    """The ``n`` keys of largest |elasticity| for ``metric``: (label, value), largest
    first; the keys a user sets, or with ``derived`` the derived defaults (each
    moves with the keys it derives from, so it is no design lever of its own)."""
    labels = {str(p.path): p.label for p in result.parameters if p.derived == derived}
    row = [
        (labels[k], v)
        for k, v in result.record["elasticity"][metric].items()
        if v is not None and k in labels
    ]
    return sorted(row, key=lambda kv: -abs(kv[1]))[:n]


def smooth_hard_warnings(result: Sensitivity) -> list[str]:
    """One line per metric whose smooth value is more than metrics.SMOOTH_HARD_WARN from its hard one."""
    out = []
    for k, info in result.record["metrics"].items():
        r = info["smooth_vs_hard"]
        if r is not None and abs(r) > mx.SMOOTH_HARD_WARN:
            out.append(
                f"{k}: smooth {info['value']:.4g} against hard {info['hard_value']:.4g} "
                f"{info['unit']} ({100 * r:+.1f} %); its derivatives are smooth contact's"
            )
    return out


def _num_cell(v) -> str:
    return "" if v is None else repr(v)


def csv_text(result: dict) -> str:
    """sensitivity.csv: one row per metric (its smooth and hard value), one column per
    key, elasticities; a row ``derived_from`` names what each derived key follows."""
    import csv
    import io

    keys = list(result["parameters"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    par = result["parameters"]
    w.writerow(["metric", "unit", "value", "hard_value", *keys])
    w.writerow(["kind", "", "", "", *(par[k]["kind"] for k in keys)])
    w.writerow(["derived_from", "", "", "", *(" ".join(par[k]["derived_from"]) for k in keys)])
    for m, info in result["metrics"].items():
        row = result["elasticity"][m]
        w.writerow(
            [
                m,
                info["unit"],
                _num_cell(info["value"]),
                _num_cell(info["hard_value"]),
                *("" if row[k] is None else repr(row[k]) for k in keys),
            ]
        )
    return buf.getvalue()


def write(out, result: Sensitivity, *, plots: bool = True) -> list[str]:
    """sensitivity.csv, sensitivity.json and one tornado_<metric>.png per metric."""
    from pathlib import Path

    from sepjax.output.files import write_record, write_text

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "sensitivity.csv", csv_text(result.record))
    write_record(out / "sensitivity.json", result.record)
    names = ["sensitivity.csv", "sensitivity.json"]
    if plots:
        from sepjax.output import plots as pl

        for m in result.record["metrics"]:
            name = f"tornado_{m}.png"
            pl.tornado(
                out / name,
                top(result, m),
                result.record["metrics"][m],
                derived=top(result, m, derived=True),
            )
            names.append(name)
    return names


def add_parser(sub) -> None:
    se = sub.add_parser(
        "sensitivity",
        help="every summary metric's derivative with respect to every numeric key (MODEL.md §13)",
        description="Forward-mode derivatives (smooth contact) of the summary metrics with "
        "respect to every numeric config key outside [sim], each changed as a config file "
        "would change it (derived keys and the trim solved again), as elasticities "
        "d ln m / d ln p (per unit of p where p is 0 or an angle). Writes sensitivity.csv, "
        "sensitivity.json and a tornado plot per metric (MODEL.md §13).",
    )
    config_args(se)
    out_args(se, plots=None)
    se.add_argument("--json", action="store_true", help="print sensitivity.json to stdout")
    se.add_argument("--no-plots", action="store_true", help="skip the tornado plots")
    se.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    cfg = Config.load(args.config, args.overrides)
    prepare(cfg)  # bad input fails here, before any output
    out = out_dir(args.out, args.force)
    print(f"sepjax: differentiating {len(mx.SCALARS)} metrics in forward mode", file=sys.stderr)
    r = run(cfg)
    write(out, r, plots=not args.no_plots)
    if args.json:
        print(json.dumps(r.record))
    else:
        print(
            "elasticities in smooth contact, the three largest of the keys you set "
            "(derived keys: sensitivity.csv)"
        )
        for m in mx.SCALARS:
            best = ", ".join(f"{k} {e:+.3g}" for k, e in top(r, m, 3))
            print(f"  {m:<22s} {best}")
    for line in smooth_hard_warnings(r):
        print(f"sepjax: warning: {line}", file=sys.stderr)
    if r.record["status"] != "ok":
        print(
            f"sepjax: warning: the smooth-mode run is not a valid separation (status "
            f"{r.record['status']}); its derivatives describe a failed launch",
            file=sys.stderr,
        )
    print(
        f"wrote {out}/ (sensitivity.csv, sensitivity.json"
        f"{', tornado plots' if not args.no_plots else ''})",
        file=sys.stderr if args.json else sys.stdout,
    )
    return 0
