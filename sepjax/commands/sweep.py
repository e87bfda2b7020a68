"""Parameter sweeps: product grids and Monte Carlo draws over config keys.

A sweep is a list of points, each a ``{"section.key": value}`` dict applied to
one base config; every point is built (derived defaults and trim redone per
point), grouped by static settings, stacked and run through ``batch.evaluate``. ``sweep.csv`` is
rewritten after every chunk (atomically), and ``sweep.json`` lists the
points, so ``--resume`` skips the rows already written.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import sys
from collections import Counter
from pathlib import Path

import jax
import numpy as np

from sepjax import batch
from sepjax import metrics as mx
from sepjax.case import prepare
from sepjax.commands.common import config_args, distributed_args, join, lost, out_args, out_dir
from sepjax.config import Config, ConfigError, parse_override
from sepjax.keys import must
from sepjax.output.files import write_text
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
        from sepjax.output import plots as pl

        pl.sweep_plots(out, keys, result, METRIC_KEYS)
    return result


def add_parser(sub) -> None:
    sw = sub.add_parser("sweep", help="evaluate a grid or a Monte Carlo batch of configs")
    config_args(sw)
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2,...",
        help="a grid axis (repeatable; the full product is run)",
    )
    sw.add_argument("--samples", type=int, help="Monte Carlo: number of draws")
    sw.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="SECTION.KEY=uniform:A:B|normal:M:S",
        help="a random key (repeatable)",
    )
    sw.add_argument("--seed", type=int, default=0, help="Monte Carlo seed (default 0)")
    sw.add_argument("--chunk", type=int, default=64, help="samples per compiled call (default 64)")
    out_args(sw, plots=None)
    sw.add_argument("--resume", type=Path, metavar="DIR", help="continue the sweep in DIR")
    sw.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    distributed_args(sw)
    sw.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
    from sepjax import distributed

    if args.resume is not None and not (args.resume / "sweep.json").is_file():
        raise ConfigError(f"--resume {args.resume}: no sweep.json there")
    joined = join(args)
    write = not joined or distributed.writes()
    folder = args.resume if args.resume is not None else args.out
    try:
        return _sweep_points(args, write)
    except batch.ProcessGroupLost as e:
        lost(
            f"sepjax: error: lost the process group ({e}); the rows finished before are in "
            f"{folder}/sweep.csv: continue with sepjax sweep --resume {folder}"
        )


def _sweep_done(table, folder, write):
    if not write:
        print(
            f"process {jax.process_index()}: evaluated its share of {len(table)} rows; "
            "process 0 writes them"
        )
        return 0
    _warn_statuses(table)
    modes = Counter(r.get("contact") or "unrecorded" for r in table)
    what = ", ".join(f"{v} in {k} contact" for k, v in modes.items())
    print(f"wrote {folder}/sweep.csv ({len(table)} rows: {what})")
    return 0


def _sweep_points(args: argparse.Namespace, write: bool) -> int:
    if args.resume is not None:
        cfg = Config.load(args.resume / "base.toml")
        table = run(
            cfg,
            [],
            args.resume,
            chunk=args.chunk,
            resume=True,
            plots=not args.no_plots,
            write=write,
        )
        return _sweep_done(table, args.resume, write)
    if args.chunk < 1:
        raise ConfigError(must("--chunk", args.chunk, "an integer >= 1"))
    if args.grid and args.samples is not None:
        raise ConfigError("sweep: give --grid (a product grid) or --samples with --vary, not both")
    if not args.grid and args.samples is None:
        raise ConfigError(
            "sweep: nothing to sweep: give --grid section.key=v1,v2,... or "
            "--samples N with --vary section.key=uniform:a:b"
        )
    if args.samples is not None:
        if args.samples < 1:
            raise ConfigError(must("--samples", args.samples, "an integer >= 1"))
        if not args.vary:
            raise ConfigError("--samples: needs at least one --vary section.key=uniform:a:b")
        points = sample_points([parse_vary(v) for v in args.vary], args.samples, args.seed)
    else:
        points = grid_points([parse_grid(g) for g in args.grid])
    cfg = Config.load(args.config, args.overrides)
    params_list = build(cfg, points)  # a bad key or value fails here, before any output
    from sepjax.stability import coarse_step, nose_out_warning

    for check in (coarse_step, nose_out_warning):
        found = [m for m in map(check, params_list) if m is not None]
        if found:
            print(
                f"sepjax: warning: {len(found)} of {len(points)} points: {found[0]}",
                file=sys.stderr,
            )
    if not write:  # process 0 checks, clears and fills the folder
        table = run(cfg, points, args.out, chunk=args.chunk, params_list=params_list, write=False)
        return _sweep_done(table, args.out, write)
    out = out_dir(args.out, args.force)
    out.mkdir(parents=True, exist_ok=True)
    import tomli_w

    from sepjax.output.files import write_text

    base = {sec: dict(t) for sec, t in cfg.values.items()}
    table = base.get("sub", {}).get("normal_coefficient_table")
    if table is not None:  # resume reads base.toml from DIR: keep the table findable
        base["sub"]["normal_coefficient_table"] = str((cfg.base_dir / table).resolve())
    write_text(out / "base.toml", tomli_w.dumps(base))
    table = run(
        cfg, points, out, chunk=args.chunk, plots=not args.no_plots, params_list=params_list
    )
    return _sweep_done(table, out, write)


def _warn_statuses(table):
    bad = Counter(r["status"] for r in table if r["status"] != "ok")
    if bad:
        what = ", ".join(f"{v} {k}" for k, v in sorted(bad.items()))
        print(
            f"sepjax: warning: {sum(bad.values())} of {len(table)} runs are not valid "
            f"separations ({what}; see the status and strikes columns)",
            file=sys.stderr,
        )
