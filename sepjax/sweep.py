"""Parameter sweeps: product grids and Monte Carlo draws over config keys.

A sweep is a list of points, each a ``{"section.key": value}`` dict applied to
one base config; every point is built (derived defaults and trim redone per
point), grouped by static settings, stacked and run through ``batch.evaluate``. ``sweep.csv`` is
rewritten after every chunk (atomically), and ``sweep.json`` lists the
points, so ``--resume`` skips the rows already written.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
from pathlib import Path

import numpy as np

from sepjax import batch
from sepjax import metrics as mx
from sepjax.case import prepare
from sepjax.config import Config, ConfigError, parse_override
from sepjax.files import write_text
from sepjax.params import common_slots

METRIC_KEYS = mx.SCALARS
DISTRIBUTIONS = ("uniform", "normal")


def parse_grid(text: str) -> tuple[str, list]:
    """``section.key=v1,v2,…`` → (key, values), each value read as TOML."""
    if "=" not in text:
        raise ConfigError(f"--grid {text!r}: must be section.key=v1,v2,...")
    key, raw = text.split("=", 1)
    values = []
    for item in raw.split(","):
        section, name, v = parse_override(f"{key.strip()}={item.strip()}")
        values.append(v)
    if not values or any(v == "" for v in values):
        raise ConfigError(f"--grid {text!r}: needs at least one value after '='")
    return f"{section}.{name}", values


def parse_vary(text: str) -> tuple[str, str, float, float]:
    """``section.key=uniform:a:b`` or ``section.key=normal:mean:std``."""
    try:
        key, spec = text.split("=", 1)
        kind, a, b = spec.split(":")
        a, b = float(a), float(b)
    except ValueError:
        raise ConfigError(
            f"--vary {text!r}: must be section.key=uniform:low:high or section.key=normal:mean:std"
        ) from None
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"--vary {text!r}: distribution {kind!r} must be uniform or normal")
    if (
        not (np.isfinite(a) and np.isfinite(b))
        or (kind == "uniform" and not a < b)
        or (kind == "normal" and not b >= 0)
    ):
        raise ConfigError(f"--vary {text!r}: need low < high (uniform) or std >= 0 (normal)")
    parse_override(f"{key.strip()}=0")  # the key's form
    return key.strip(), kind, a, b


def grid_points(grids: list[tuple[str, list]]) -> list[dict]:
    keys = [k for k, _ in grids]
    if len(set(keys)) != len(keys):
        raise ConfigError("--grid: a key is given twice")
    return [dict(zip(keys, combo)) for combo in itertools.product(*(v for _, v in grids))]


def sample_points(varies, n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    cols = {}
    for key, kind, a, b in varies:
        cols[key] = rng.uniform(a, b, n) if kind == "uniform" else rng.normal(a, b, n)
    return [{k: float(v[i]) for k, v in cols.items()} for i in range(n)]


def build(cfg: Config, points: list[dict], *, contact: str | None = None):
    """Params for every point (trim per point), all built for the largest gasket
    count among them (``params.common_slots``: a sweep over counts is one batch)
    unless the points set ``gaskets.max_count`` themselves; ConfigError names the
    point."""
    out = []
    for i, point in enumerate(points):
        sections: dict = {}
        for key, v in point.items():
            section, name = key.split(".", 1)
            if section == "gaskets" and name == "count" and isinstance(v, float) and v.is_integer():
                v = int(v)
            sections.setdefault(section, {})[name] = v
        if contact is not None:
            sections.setdefault("sim", {})["contact"] = contact
        try:
            params, _ = prepare(cfg.with_values(**sections))
        except ConfigError as e:
            raise ConfigError(f"point {i} ({_fmt(point)}): {e}") from None
        out.append(params)
    if any("gaskets.max_count" in point for point in points):
        return out  # slot counts chosen per point: one batch per count
    return common_slots(out)


def _fmt(point):
    return ", ".join(f"{k}={v}" for k, v in point.items())


def rows(points, result: batch.BatchResult, params_list) -> list[dict]:
    """sweep.csv rows: the point's keys, the scalar summary keys, the contact mode, then
    status."""
    out = []
    for i, point in enumerate(points):
        s = mx.summary(result.sample(i), params_list[i])
        row = dict(point)
        row.update({k: s[k] for k in METRIC_KEYS})
        row["contact"] = s["contact"]
        row["status"] = batch.STATUS[int(result.status[i])]
        row["strikes"] = ";".join(x["kind"] for x in s["strikes"])
        out.append(row)
    return out


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_csv(path: Path, keys: list[str], table: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = [*keys, *METRIC_KEYS, "contact", "status", "strikes"]
    w.writerow(cols)
    for r in table:  # rows resumed from a sweep.csv of before the contact column: ""
        w.writerow([_cell(r.get(c)) for c in cols])
    write_text(path, buf.getvalue())


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run(
    cfg: Config,
    points: list[dict],
    out: Path,
    *,
    chunk=64,
    resume=False,
    progress=True,
    plots=True,
    contact=None,
    params_list=None,
    write=True,
) -> list[dict]:
    """Evaluate ``points`` into ``out``; returns the table of rows.

    Points that differ in a static setting (``sim.contact``, the step count, a
    ``gaskets.max_count`` the points set, …) run as separate batches, one compiled program
    per group, groups in order of first appearance; ``sweep.csv`` keeps the
    points' order. ``params_list`` (from ``build``) saves building them again.
    With ``write`` False (a process other than 0 of a distributed sweep) the
    rows are computed and returned but nothing is written; a resume still
    reads ``out``.
    """
    if write:
        out.mkdir(parents=True, exist_ok=True)
    done: list[dict] = []
    if resume:
        state = json.loads((out / "sweep.json").read_text())
        points, keys = state["points"], state["keys"]
        if (out / "sweep.csv").exists():
            done = read_csv(out / "sweep.csv")
    else:
        keys = list(points[0])
        if write:
            write_text(out / "sweep.json", json.dumps({"keys": keys, "points": points}) + "\n")
    if params_list is None:
        params_list = build(cfg, points, contact=contact)
    groups = batch.groups(params_list)
    # Groups run one after another, so the rows written are a prefix of this
    # order; the CSV holds them sorted by point.
    order = [i for g in groups for i in g]
    table = dict(zip(sorted(order[: len(done)]), (dict(r) for r in done)))

    for g in groups:
        start = sum(i in table for i in g)
        if start == len(g):
            continue

        def on_chunk(lo, hi, res, g=g):
            idx = g[lo:hi]
            new = rows([points[i] for i in idx], res, [params_list[i] for i in idx])
            table.update(zip(idx, new))
            if write:
                write_csv(out / "sweep.csv", keys, [table[i] for i in sorted(table)])

        stacked = batch.stack([params_list[i] for i in g])
        batch.evaluate(
            stacked, chunk=chunk, progress=progress and write, on_chunk=on_chunk, start=start
        )
    if not write:
        return [table[i] for i in sorted(table)]
    result = read_csv(out / "sweep.csv")
    if plots:
        from sepjax import plots as pl

        pl.sweep_plots(out, keys, result, METRIC_KEYS)
    return result
