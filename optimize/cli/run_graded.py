"""``--layout graded`` and ``--launch shaped``: one graded run, or one per count of
a ``[design] count = [lo, hi]`` range, robust or nominal, resumable."""

from __future__ import annotations

import dataclasses
import math
import shutil
import sys
import time
from pathlib import Path

from optimize import robust, store
from optimize.cli import shared
from optimize.constraints import DesignTable
from sepjax.case import prepare
from sepjax.commands.common import (
    EXIT_FAILED,
    out_dir,
)
from sepjax.config import Config, ConfigError, as_run
from sepjax.output.files import write_json


def resumes(a) -> bool:
    """Whether ``--resume DIR`` names a graded run's folder."""
    path = None if a.resume is None else a.resume / "run.json"
    return path is not None and path.is_file() and store.read_json(path).get("layout") == "graded"


def _graded_robust(cfg: Config, base, s: dict, fresh: bool = True):
    """The Robust of ``--layout graded --robust``: the config's [uncertainty] drawn on
    the run's own gasket slots, M search conditions and the fresh ones. ``cfg`` is the
    user's config, not the run's config.toml: that one holds the nominal trim, and each
    condition derives and trims from what the user left to derive. ``fresh`` False:
    the search conditions stand in for the fresh ones (a baseline that is not
    scored again)."""
    from optimize import graded

    unc = shared.uncertainty_of(cfg)
    launch = [k for k in unc.keys if k.startswith("launch.")]
    if s.get("launch") == "shaped" and launch:
        raise ConfigError(
            f"uncertainty.{launch[0]}: --launch shaped designs the thrust history, which "
            "replaces the config's launch in every condition; drop the key"
        )
    m = s["samples"] or unc.samples
    fresh_seed = unc.seed + robust.FRESH_SEED_OFFSET
    c = robust.conditions(cfg, unc, base, m, unc.seed, pad=False)
    f = c
    if fresh:
        f = robust.conditions(cfg, unc, base, s["fresh_samples"], fresh_seed, block=m, pad=False)
    return graded.Robust(robust.parse_measure(s["robust"]), c, f, unc.seed, fresh_seed)


def run(a) -> int:
    """``--layout graded``: one process; the result table on stdout. With ``[design]
    count = [lo, hi]``, one graded run per count in ``DIR/count-N/`` and the best of
    them at the top."""
    from optimize import graded

    if a.weight is None and a.resume is None:
        raise ConfigError(
            "--weight: required with --layout graded or --launch shaped (a number in [0, 1])"
        )
    if a.pareto is not None:
        raise ConfigError("--layout graded: runs one weight, without --pareto yet")
    if a.robust_steps is not None or a.nominal is not None:
        raise ConfigError(
            "--robust-steps, --nominal: the uniform robust optimiser's; with --layout graded "
            "--robust, --steps sets the robust search's steps"
        )
    if not (math.isfinite(a.vibration_weight) and a.vibration_weight >= 0):
        shared.bad("--vibration-weight", a.vibration_weight, ">= 0")
    if a.resume is not None:
        out = a.resume
        s = store.read_json(out / "run.json")
        try:
            store.check_run_format(s, out)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        cfg = Config.load(out / "config.toml")
        if a.steps is not None and a.steps != s["steps"]:
            s["steps"] = a.steps  # the schedule's length from now on, for a later resume too
            write_json(out / "run.json", s)
    else:
        cfg = Config.load(a.config, a.overrides)
        s = {
            "format": store.RUN_FORMAT,
            "layout": "graded",
            "gaskets": a.layout,
            "launch": a.launch,
            "weight": a.weight,
            "vibration_weight": a.vibration_weight,
            "steps": a.steps or graded.STEPS,
            "temperature": a.temperature,
            "checkpoint_every": a.checkpoint_every,
            "design": cfg.values.get("design", {}),
            # the user's config: robust conditions and other counts derive and trim from
            # it (config.toml holds the nominal trim and the config's count's layout)
            "source": {"values": cfg.values, "base_dir": str(cfg.base_dir.resolve())},
        }
        if a.robust is not None:
            s |= {"robust": a.robust, "samples": a.samples, "fresh_samples": a.fresh_samples}
    table = DesignTable.read(s["design"])
    if s.get("launch") == "shaped":  # the knot forces join what varies, or vary alone
        vary = table.vary if s.get("gaskets", "graded") == "graded" else ()
        table = dataclasses.replace(
            table, vary=tuple(v for v in vary if v != "launch") + ("launch",)
        )
    source = None if "source" not in s else Config(s["source"]["values"], s["source"]["base_dir"])
    counts = [table.count]
    if isinstance(table.count, tuple):
        counts = list(range(table.count[0], table.count[1] + 1))
    if table.count is not None and len(counts) == 1:
        cfg = cfg.with_values(gaskets={"count": table.count})
    base, _ = prepare(cfg)
    robust_run = s.get("robust") is not None
    extra = {"uncertainty": source.values["uncertainty"]} if robust_run else {}
    if a.resume is None:
        out = out_dir(a.out, a.force)
        out.mkdir(parents=True, exist_ok=True)
        store.write_toml(out / "config.toml", as_run(base) | extra)
        write_json(out / "run.json", s)
    t0 = time.perf_counter()
    if len(counts) == 1:
        resume = graded.load_checkpoint(out) if a.resume is not None else None
        rob = _graded_robust(source, base, s) if robust_run else None
        r = _graded_count(a, s, base, table, out, resume, rob, extra)
        results = {r.count: r}
    else:  # each count a graded run of its own, from the user's config at that count
        ref, _ = prepare(source)  # the config's own layout: every count's baseline
        reference = (ref, _graded_robust(source, ref, s, fresh=False) if robust_run else None)
        bases = {n: prepare(source.with_values(gaskets={"count": n}))[0] for n in counts}
        results, stopped = {}, False
        try:
            for n in counts:
                sub = out / f"count-{n}"
                if a.resume is None and sub.exists():  # --force: an older run's count
                    shutil.rmtree(sub)
                sub.mkdir(exist_ok=True)
                resume = None
                if a.resume is not None and (sub / "checkpoint.npz").is_file():
                    resume = graded.load_checkpoint(sub)
                rob_n = _graded_robust(source, bases[n], s) if robust_run else None
                print(f"optimize: count {n} of {counts[0]}..{counts[-1]}", file=sys.stderr)
                table_n = dataclasses.replace(table, count=n)
                results[n] = _graded_count(
                    a, s, bases[n], table_n, sub, resume, rob_n, extra, reference
                )
                if results[n].interrupted:
                    break
        except KeyboardInterrupt:  # between two counts' Adam loops: the finished ones stand
            stopped = True
        if not results:
            print(
                "optimize: interrupted before a count finished; continue with "
                f"python -m optimize --resume {out}",
                file=sys.stderr,
            )
            return 130
        r = graded.best_of_counts(results)
        graded.write(out, r, plots=not a.no_plots, extra=extra, counts=results)
        print(graded.count_lines(results, r.count), file=sys.stderr)
        if stopped:
            r = dataclasses.replace(r, interrupted=True)
    print(graded.report(r))
    for line in r.at_bounds:
        print(f"optimize: warning: {line}", file=sys.stderr)
    if r.rejected_steps:
        print(
            f"optimize: warning: {r.rejected_steps} of {r.steps} steps had a non-finite "
            "gradient and kept the design",
            file=sys.stderr,
        )
    print(
        f"optimize: {sum(x.steps for x in results.values())} steps in "
        f"{time.perf_counter() - t0:.1f} s; wrote {out}/",
        file=sys.stderr,
    )
    if r.interrupted or any(x.interrupted for x in results.values()):
        print(
            f"optimize: interrupted; kept the best layout so far; continue with "
            f"python -m optimize --resume {out}",
            file=sys.stderr,
        )
        return 130
    if r.graded is not None and r.best_params is None:
        print(
            "optimize: error: no catalogue layout near the graded one met every [design] "
            "constraint in hard contact (result.json lists its values against them)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    if r.graded is None:
        print(
            "optimize: error: no layout met every [design] constraint in hard contact "
            "(result.json lists the best uniform layout's values against them)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def _graded_count(a, s: dict, base, table, out: Path, resume, rob, extra: dict, reference=None):
    """One graded run at ``table.count`` (base's count) into ``out``, with its
    checkpoints; ``reference`` as in ``graded.run``."""
    from optimize import graded

    r = graded.run(
        base,
        table,
        s["weight"],
        vibration_weight=s["vibration_weight"],
        steps=s["steps"],
        temperature=s["temperature"],
        progress=True,
        resume=resume,
        checkpoint=lambda at: graded.save_checkpoint(out, at),
        checkpoint_every=s["checkpoint_every"],
        rob=rob,
        reference=reference,
    )
    graded.write(out, r, plots=not a.no_plots, extra=extra)
    return r
