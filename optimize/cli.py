"""python -m optimize: tune the gasket design against J (MODEL.md §9): the uniform
layout (k_e, n, Δl), or with --layout graded a stiffness per gasket and per wall and
free positions under the constraints of the config's [design] table.

python -m optimize [CONFIG] --weight W --steps N --out DIR [--set section.key=value ...]
python -m optimize [CONFIG] --weight W --layout graded [--vibration-weight V] --out DIR
python -m optimize [CONFIG] --weight W --launch shaped [--layout graded] --out DIR
python -m optimize [CONFIG] --weight W --evaluate [--design stiffness=..,count=..,spacing=..] [--json]
python -m optimize [CONFIG] --pareto K --steps N --out DIR
python -m optimize --resume DIR [--steps N]
python -m optimize CONFIG --weight W --robust mean|cvar:0.9 [--samples M] --out DIR
python -m optimize CONFIG --weight W --layout graded --robust cvar:0.9 [--samples M] --out DIR

With --robust, CONFIG's [uncertainty] table gives the launch conditions
(MODEL.md §13): the nominal optimum is found first, then refined against the
mean or the CVaR of J over M sampled conditions, and both designs are scored
in hard mode on a fresh sample of 256 conditions (result.json). With --layout
graded, the graded run's every J is the measure over the M conditions and every
[design] limit holds in each of them (MODEL.md §13).

Size (about 1000 lines): the parser and the run kinds it starts (uniform, Pareto,
robust, graded over a range of counts, --evaluate), each reading its flags, checking
them and writing its report; their domain logic lives in loop, graded, robust and
store. Splitting it per run kind is open (issue 30).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import math
import shutil
import sys
import time
from pathlib import Path

import jax
import numpy as np

from optimize import design as dz
from optimize import loop, robust, store
from optimize import objective as ob
from optimize import table as design_table
from optimize.constraints import DesignTable, feasible, rows, violations
from sepjax import batch, distributed
from sepjax import metrics as mx
from sepjax import uncertainty as un
from sepjax.case import prepare
from sepjax.commands.common import (
    EXIT_FAILED,
    EXIT_USAGE,
    FORCE_HELP,
    check_out,
    config_args,
    distributed_args,
    join,
    lost,
    out_dir,
    setup_process,
)
from sepjax.config import Config, ConfigError, as_run
from sepjax.derived import derive
from sepjax.keys import must
from sepjax.output.files import write_json, write_text
from sepjax.params import exact_slots, with_slots

PAPER_STIFFNESS = (2.5e5, 5e5, 1e6)  # §4.2, n = 20


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m optimize",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    config_args(ap)
    ap.add_argument("--weight", type=float, help="w in [0, 1]: 1 weighs pitch only, 0 load only")
    ap.add_argument("--steps", type=int, help=f"Adam steps (default {loop.STEPS})")
    ap.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    ap.add_argument("--force", action="store_true", help=FORCE_HELP)
    ap.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")
    ap.add_argument("--evaluate", action="store_true", help="print J and its gradient only")
    ap.add_argument("--design", help="with --evaluate: stiffness=..,count=..,spacing=..")
    ap.add_argument("--json", action="store_true", help="with --evaluate: print JSON")
    ap.add_argument("--pareto", type=int, metavar="K", help="K weights in [0, 1], vmapped")
    ap.add_argument(
        "--lr",
        type=float,
        default=0.1,
        help="Adam step size on the unconstrained design (default 0.1)",
    )
    ap.add_argument(
        "--count-width",
        type=float,
        default=0.25,
        help="with --evaluate: τ_n of the relaxed count, for ∂J/∂n (MODEL.md §8, default 0.25)",
    )
    ap.add_argument(
        "--temperature",
        type=float,
        default=ob.DEFAULT_TEMPERATURE,
        help="smooth-max temperature as a fraction of the baseline maxima (default 0.01)",
    )
    ap.add_argument(
        "--screen",
        type=int,
        default=loop.SCREEN,
        metavar="N",
        help="hard-mode designs screened over the bounds before the gradient "
        f"steps, each weight starting from its best (0: start from the config's "
        f"design; default {loop.SCREEN})",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=int,
        default=5,
        metavar="N",
        help="write a checkpoint every N steps (default 5)",
    )
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    ap.add_argument(
        "--layout",
        choices=("uniform", "graded"),
        default="uniform",
        help="uniform: one k_e, n and spacing (default); graded: a stiffness per "
        "gasket and per wall, and the positions, under CONFIG's [design] table",
    )
    ap.add_argument(
        "--launch",
        choices=("constant", "shaped"),
        default="constant",
        help="constant: CONFIG's launch thrust (default); shaped: the knot forces of a "
        "piecewise-linear push are design variables too, at the impulse and push "
        "length of [design] impulse_Ns and max_push_s (default: CONFIG's), under "
        "max_thrust_N (MODEL.md §4.4); alone, or with --layout graded",
    )
    ap.add_argument(
        "--vibration-weight",
        type=float,
        default=0.0,
        metavar="V",
        help="with --layout graded: adds V times the vibration load over the "
        "baseline's to J (MODEL.md §9; default 0)",
    )
    ap.add_argument(
        "--robust",
        metavar="MEASURE",
        help="minimise the mean or cvar:a (e.g. cvar:0.9) of J over the conditions "
        "of the config's [uncertainty] table (MODEL.md §13)",
    )
    ap.add_argument(
        "--samples",
        type=int,
        metavar="M",
        help="with --robust: conditions per step (default: [uncertainty] samples, "
        f"else {un.SETTINGS['samples']})",
    )
    ap.add_argument(
        "--robust-steps",
        type=int,
        metavar="N",
        help=f"with --robust: Adam steps on the robust objective (default {robust.STEPS})",
    )
    ap.add_argument(
        "--nominal",
        type=Path,
        metavar="DIR",
        help="with --robust: take the nominal optimum from DIR/result.json of an "
        "earlier run at the same weight instead of searching for it",
    )
    ap.add_argument(
        "--fresh-samples",
        type=int,
        default=robust.FRESH_SAMPLES,
        metavar="M",
        help="with --robust: conditions of the final hard-mode evaluation "
        f"(default {robust.FRESH_SAMPLES})",
    )
    distributed_args(ap, "the run")
    return ap


def _then(a) -> str:
    """What to do after a run across processes stopped early."""
    folder = a.resume or a.out
    if a.robust is None and (folder / "checkpoint.npz").is_file():
        return f"continue from its last checkpoint with python -m optimize --resume {folder}"
    return "run it again (no checkpoint was written)"


def _say(write: bool, line: str) -> None:
    """A progress line on stderr, from the process that writes (all but one are quiet)."""
    if write:
        print(line, file=sys.stderr)


def _bad(name, value, allowed):
    raise ConfigError(must(name, value, allowed))


def _check_args(a):
    if a.weight is not None and not (math.isfinite(a.weight) and 0 <= a.weight <= 1):
        _bad("--weight", a.weight, "in [0, 1]")
    if a.steps is not None and a.steps < 1:
        _bad("--steps", a.steps, "an integer >= 1")
    if not (math.isfinite(a.lr) and a.lr > 0):
        _bad("--lr", a.lr, "> 0")
    if not (math.isfinite(a.count_width) and a.count_width > 0):
        _bad("--count-width", a.count_width, "> 0")
    if not (math.isfinite(a.temperature) and 0 < a.temperature <= 1):
        _bad("--temperature", a.temperature, "in (0, 1]")
    if a.screen < 0:
        _bad("--screen", a.screen, "an integer >= 0")
    if a.checkpoint_every < 1:
        _bad("--checkpoint-every", a.checkpoint_every, "an integer >= 1")
    if a.pareto is not None and a.pareto < 2:
        _bad("--pareto", a.pareto, "an integer >= 2")
    if a.robust is not None:
        robust.parse_measure(a.robust)
        for flag, given in (
            ("--pareto", a.pareto is not None),
            ("--evaluate", a.evaluate),
            ("--resume", a.resume is not None),
        ):
            if given:
                raise ConfigError(f"--robust: cannot be combined with {flag}")
    elif a.samples is not None or a.robust_steps is not None or a.nominal is not None:
        raise ConfigError("--samples, --robust-steps, --nominal: only with --robust")
    if a.samples is not None and a.samples < 2:
        _bad("--samples", a.samples, "an integer >= 2")
    if a.robust_steps is not None and a.robust_steps < 1:
        _bad("--robust-steps", a.robust_steps, "an integer >= 1")
    if a.fresh_samples < 1:
        _bad("--fresh-samples", a.fresh_samples, "an integer >= 1")
    if a.resume is None and a.pareto is None and a.weight is None:
        raise ConfigError("--weight: required (a number in [0, 1]) unless --pareto or --resume")


def parse_design(text: str | None, base) -> dz.Design:
    d = dz.of_params(base).as_dict()
    if text:
        for item in text.split(","):
            key, _, value = item.partition("=")
            key = key.strip()
            if key not in dz.NAMES:
                raise ConfigError(f"--design {key!r}: unknown; use stiffness, count, spacing")
            try:
                d[key] = float(value)
            except ValueError:
                raise ConfigError(must(f"--design {key}", value, "a number")) from None
    # float64 arrays like every built leaf (not weakly typed Python floats), so
    # --evaluate runs the library's compiled program
    return dz.Design(**{k: np.asarray(v, np.float64) for k, v in d.items()})


def _evaluate(a) -> int:
    cfg = Config.load(a.config, a.overrides)
    base, _ = prepare(cfg)
    # a float64 array like every built leaf, so the program matches the library's
    base = base.replace(gaskets=base.gaskets.replace(count_width=np.asarray(a.count_width)))
    smooth = ob.with_mode(base, "smooth")
    d = parse_design(a.design, base)
    try:
        if a.design:  # the optimiser's box (the config's own design may lie outside it)
            dz.check_inside(d, dz.Bounds.for_params(base))
        dz.apply(smooth, d)  # concrete: the one-line range checks of Params
    except ValueError as e:
        raise ConfigError(f"--design: {e}") from None
    obj = ob.baseline(base, a.weight, temperature=a.temperature)
    t, g = ob.value_and_grad_jit(d, smooth, obj)
    out = {
        "objective": float(t.objective),
        "pitch_term": float(t.pitch_term),
        "load_term": float(t.load_term),
        "penalty": float(t.penalty),
        "gradient": g.as_dict(),
        "design": d.as_dict(),
        "weight": a.weight,
    }
    if a.json:
        print(json.dumps(out))
    else:
        print(
            f"J = {out['objective']:.6g}  (pitch term {out['pitch_term']:.6g}, "
            f"load term {out['load_term']:.6g}, penalty {out['penalty']:.3g})"
        )
        units = {"stiffness": "1/(N/m)", "count": "per gasket", "spacing": "1/m"}
        for k, v in out["gradient"].items():
            print(f"  dJ/d{k:<9s} = {v: .6g} {units[k]}")
    return 0


def _settings(a, weights, refs, steps) -> dict:
    return {
        "format": store.RUN_FORMAT,
        "weights": [float(w) for w in weights],
        "pareto": a.pareto is not None,
        "screen": a.screen,
        "steps": steps,
        "lr": a.lr,
        "temperature": a.temperature,
        "checkpoint_every": a.checkpoint_every,
        "refs": [float(r) for r in refs],
        "optimizer": "adam (optax.scale_by_adam), cosine-decayed step size",
    }


def _start(a, write: bool):
    """(out, settings, setup, state) for a new run or a resumed one; only a
    process that ``write``s touches the folder."""
    if a.resume is not None:
        out = a.resume
        if not (out / "run.json").is_file() or not (out / "checkpoint.npz").is_file():
            raise ConfigError(f"--resume {out}: no run.json and checkpoint.npz there")
        s = store.read_json(out / "run.json")
        base, _ = prepare(Config.load(out / "config.toml"))
        try:
            store.check_run_format(s, out)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        table = DesignTable.read(s.get("design"))
        setup, _ = loop.prepare(base, s["weights"], refs=s["refs"], table=table)
        pw = s["weights"] if s["pareto"] else None
        state = store.load_checkpoint(out, loop.initial_state(setup), pareto_weights=pw)
        batch.sync("read the checkpoint")  # before process 0 writes the next one
        if a.steps is not None:
            s["steps_total"] = a.steps
        return out, s, setup, state
    cfg = Config.load(a.config, a.overrides)
    base, _ = prepare(cfg)
    out = out_dir(a.out, a.force) if write else a.out
    weights = np.linspace(0, 1, a.pareto) if a.pareto is not None else [a.weight]
    steps = a.steps or loop.STEPS
    design = cfg.values.get("design", {})
    table = DesignTable.read(design)
    table.check_launch(False)
    setup, refs = loop.prepare(base, weights, temperature=a.temperature, table=table)
    s = _settings(a, weights, refs, steps) | {"design": design}
    if write:
        out.mkdir(parents=True, exist_ok=True)
        store.write_toml(out / "config.toml", as_run(base))
        write_json(out / "run.json", s)
    start = None
    if a.screen > 0:
        t0 = time.perf_counter()
        start, j = loop.screen(setup, a.screen)
        _say(
            write,
            f"optimize: screened {len(loop.screen_designs(setup.bounds, a.screen)) + 1} "
            f"hard-mode designs in {time.perf_counter() - t0:.1f} s; best hard-mode J "
            + ", ".join(f"{v:.4g}" for v in j),
        )
    return out, s, setup, loop.initial_state(setup, start)


def _optimize(a, write: bool = True) -> int:
    out, s, setup, state = _start(a, write)
    total = s.get("steps_total", s["steps"])
    pw = s["weights"] if s["pareto"] else None
    from tqdm.auto import tqdm

    interrupted = False
    bar = None
    k = len(s["weights"])
    p0 = np.degrees(np.asarray(setup.obj_smooth.pitch_ref))
    f0 = np.asarray(setup.obj_smooth.load_ref) / 1e3
    try:
        while state.step < total:
            state = loop.advance(state, setup, s["lr"], s["steps"])
            if bar is None:  # the first step compiled: the bar's clock starts after it
                bar = tqdm(
                    total=total, initial=state.step, unit="step", desc="optimize", disable=not write
                )
            else:
                bar.update(1)
            # smooth J, and its smooth maxima in physical units, for every weight
            labels = [""] if k == 1 else [f"w={w:g} " for w in s["weights"]]
            bar.set_postfix_str(
                " | ".join(
                    f"{labels[i]}J={r[2]:.4f} pitch={r[3] * p0[i]:.3f}° load={r[4] * f0[i]:.2f} kN"
                    for i, r in enumerate(state.history[-k:])
                )
            )
            if write and state.step % s["checkpoint_every"] == 0:
                store.save_checkpoint(out, state, pareto_weights=pw)
    except KeyboardInterrupt:
        if jax.process_count() > 1:  # the others may be a step apart: no common finish
            raise
        interrupted = True
        print("\noptimize: interrupted; keeping the best design so far", file=sys.stderr)
    finally:
        if bar is not None:
            bar.close()
    if write:
        store.save_checkpoint(out, state, pareto_weights=pw)
    code = _finish(out, s, setup, state, interrupted, plots=not a.no_plots, write=write)
    return 130 if interrupted else code


def _metrics_row(terms, i, params) -> dict:
    m = mx.Metrics(*(np.asarray(v)[i] for v in terms.metrics))
    return mx.summary(m, params)


def _conclude(s, setup, state, interrupted):
    """The hard-mode results of every weight (result.json rows) and the first weight's
    candidates' J, from the candidates, the polish and the full-run check."""
    designs, searched, tried = loop.candidates(state, setup)
    designs, searched = loop.polish(setup, designs, searched)
    winners = loop.verify(setup, designs)
    moved = np.abs(np.asarray(winners.objective) - np.asarray(searched.objective))
    if np.any(moved > 1e-9):  # stage 2 is the same run: J should not move
        print(
            f"optimize: warning: the full run moves J by up to {moved.max():.3g} from the "
            "shortened search's value",
            file=sys.stderr,
        )
    best_smooth = loop.designs_of(state.best_z, state.count, setup.bounds)
    keys = setup.obj_hard.limit_keys
    results = []
    for i, w in enumerate(s["weights"]):
        k, n, sp = (float(v) for v in designs[i])
        params = dz.apply(setup.hard, dz.Design(k, n, sp))
        summary = _metrics_row(winners, i, params)
        m = mx.Metrics(*(np.asarray(v)[i] for v in winners.metrics))
        values = np.asarray(setup.obj_hard.limit_values)[i] if keys else ()
        limits = dict(zip(keys, (float(v) for v in values)))
        g = np.asarray(violations(m, keys, values))
        results.append(
            {
                "weight": float(w),
                "objective": float(winners.objective[i]),
                "pitch_term": float(winners.pitch_term[i]),
                "load_term": float(winners.load_term[i]),
                "penalty": float(winners.penalty[i]),
                "design": {"stiffness": k, "count": int(round(n)), "spacing": sp},
                "smooth": {
                    "objective": float(state.best_objective[i]),
                    "design": dz.Design(*best_smooth[i]).as_dict(),
                },
                "metrics": summary,
                "constraints": rows(summary, g, limits),
                "feasible": feasible(g, mx.status(m)),
                "steps": state.step,
                "interrupted": interrupted,
                "contact": "hard",
            }
        )
    return results, tried


def _finish(out, s, setup, state, interrupted, *, plots=True, write=True):
    results, tried = _conclude(s, setup, state, interrupted)
    # batches (collectives under jax.distributed): every process takes part
    cases = paper_cases(setup) if s["pareto"] and plots else None
    if not write:
        print(f"process {jax.process_index()}: evaluated its share; process 0 writes {out}/")
        return 0
    results = _keep_better_on_disk(out, results)
    if not s["pareto"]:
        r = results[0]
        d = r["design"]
        params = dz.apply(setup.hard, dz.Design(d["stiffness"], float(d["count"]), d["spacing"]))
        # the design's own gaskets, not the optimiser's padded slots
        params = with_slots(params, exact_slots(params.gaskets.count))
        store.write_toml(out / "best.toml", as_run(params))
        own = loop.verify(setup, loop.own_design(setup))  # the program of the final designs
        base = design_table.column(float(own.objective[0]), _metrics_row(own, 0, setup.hard))
        r = r | {
            "table": {"baseline": base, "design": design_table.column(r["objective"], r["metrics"])}
        }
        write_json(out / "result.json", r)
        print(
            f"best integer design: k_e = {d['stiffness']:.6g} N/m, n = {d['count']}, "
            f"Δl = {d['spacing']:.6g} m; hard-mode J = {r['objective']:.5g} "
            f"(the config's own design scores 1)"
        )
        print("\n".join(design_table.lines([("baseline", base), ("design", r["table"]["design"])])))
    else:
        _write_pareto(out, results, cases)
    for r in results:
        for line in design_table.constraint_lines(r["constraints"]):
            print(line if not s["pareto"] else f"  weight {r['weight']:g}:{line}")
        if not r["metrics"]["valid"]:
            print(
                f"optimize: warning: weight {r['weight']:g}: no candidate design separates "
                f"cleanly; the one kept has status {r['metrics']['status']}",
                file=sys.stderr,
            )
    if plots:
        from optimize import plots as pl

        pl.history_plots(
            out,
            state.history,
            hard=_hard_marks(state, tried[0], results[0]),
            final=results[0]["design"],
        )
    print(f"wrote {out}/")
    broken = [r["weight"] for r in results if r["metrics"]["valid"] and not r["feasible"]]
    if broken:
        print(
            "optimize: error: no design met every [design] limit in hard contact at weight "
            + ", ".join(f"{w:g}" for w in broken)
            + " (result.json lists the best design's values against them)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def _hard_marks(state, tried, result) -> list:
    """(step, hard J, label) of the first weight's integer designs for objective.png:
    Adam's start, best and last design (from ``candidates``) and the final one."""
    rows = [r for r in state.history if r[0] == 0]
    if not rows:
        return [(0, result["objective"], "final design")]
    best = min((r for r in rows if np.isfinite(r[2])), key=lambda r: r[2], default=rows[-1])
    return [
        (rows[0][1], tried[2], "start"),
        (best[1], tried[0], "Adam's best"),
        (rows[-1][1], tried[1], "Adam's last"),
        (rows[-1][1], result["objective"], "final (after the polish, full run)"),
    ]


def _keep_better_on_disk(out, results):
    """A resumed run never replaces a better valid design already in result.json."""
    path = out / "result.json"
    if not path.is_file():
        return results
    old = store.read_json(path)
    old = old.get("front", [old])
    by_weight = {float(r["weight"]): r for r in old if "objective" in r}
    kept = []
    for r in results:
        o = by_weight.get(r["weight"])
        if (
            o is not None
            and o["metrics"].get("valid", True)
            and o.get("feasible", True)
            and o["objective"] < r["objective"]
        ):
            print(
                f"optimize: weight {r['weight']:g}: keeping the design already in {path} "
                f"(hard-mode J {o['objective']:.5g} against {r['objective']:.5g} now)",
                file=sys.stderr,
            )
            r = o
        kept.append(r)
    return kept


def _write_pareto(out, results, cases):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = [
        "weight",
        "objective",
        "pitch_term",
        "load_term",
        "stiffness",
        "count",
        "spacing",
        "pitch_sub_deg",
        "peak_load_N",
        "status",
    ]
    w.writerow(cols)
    for r in results:
        d, m = r["design"], r["metrics"]
        w.writerow(
            [
                repr(v)
                for v in (
                    r["weight"],
                    r["objective"],
                    r["pitch_term"],
                    r["load_term"],
                    d["stiffness"],
                    d["count"],
                    d["spacing"],
                    m["pitch_sub_deg"],
                    m["peak_load_N"],
                )
            ]
            + [m["status"]]
        )
    write_text(out / "pareto.csv", buf.getvalue())
    write_json(out / "result.json", {"front": results})
    if cases is not None:
        from optimize import plots as pl

        pl.pareto_plot(out, [r["metrics"] | {"weight": r["weight"]} for r in results], cases)


def paper_cases(setup) -> list[dict]:
    """The paper's §4.2 cases (n = 20, evenly spaced) in hard mode, on the search's
    run length (their stage-2 pitch and load, all the front plots, end before it)."""
    base = setup.search
    n = 20.0
    sp = float(
        derive(
            base.replace(gaskets=base.gaskets.replace(count=n)), ["gaskets.spacing"], concrete=True
        )["gaskets"].spacing
    )
    # In the (weights, N_CANDIDATES) block the finish compiled: no new program.
    rows_k = len(jax.tree_util.tree_leaves(setup.obj_hard)[0])
    paper = np.resize(np.array(PAPER_STIFFNESS, float), loop.N_CANDIDATES)
    k = np.tile(paper, (rows_k, 1))
    t = loop.hard_terms(k, np.full_like(k, n), np.full_like(k, sp), base, setup.obj_hard)
    rows = []
    for j, ke in enumerate(PAPER_STIFFNESS):
        m = mx.Metrics(*(np.asarray(v)[0, j] for v in t.metrics))
        rows.append(
            {
                "label": f"paper n=20, k_e={ke:.3g}",
                "pitch_sub_deg": float(np.degrees(m.pitch_sub)),
                "peak_load_N": float(m.peak_load),
            }
        )
    return rows


def _robust(a, write: bool = True) -> int:
    """The nominal optimum, then its robust refinement, both scored on a fresh sample."""
    measure = robust.parse_measure(a.robust)
    cfg = Config.load(a.config, a.overrides)
    unc = _uncertainty(cfg)
    if cfg.values.get("design"):
        raise ConfigError(
            "--robust: does not honour a [design] table yet; run without "
            "one, or optimise the nominal design under it without --robust"
        )
    base, _ = prepare(cfg)
    m = a.samples or unc.samples
    c = robust.conditions(cfg, unc, base, m, unc.seed)
    fresh = robust.conditions(
        cfg, unc, base, a.fresh_samples, unc.seed + robust.FRESH_SEED_OFFSET, block=m
    )
    known = _read_nominal(a.nominal, a.weight) if a.nominal is not None else None
    out = out_dir(a.out, a.force) if write else a.out
    steps, rsteps = a.steps or loop.STEPS, a.robust_steps or robust.STEPS
    setup, refs = loop.prepare(base, [a.weight], temperature=a.temperature)
    if known is not None:
        try:  # a design past this config's slots would lose its gaskets silently under jit
            dz.check_inside(dz.Design(**known["design"]), setup.bounds)
        except ValueError as e:
            raise ConfigError(
                f"--nominal {a.nominal}: its design is outside this run's bounds ({e})"
            ) from None
    s = _settings(a, [a.weight], refs, steps) | {
        "robust": str(measure),
        "samples": m,
        "seed": unc.seed,
        "robust_steps": rsteps,
        "uncertainty": un.flatten(cfg.values["uncertainty"]),
    }
    tree = as_run(base)
    tree["uncertainty"] = cfg.values["uncertainty"]
    if write:
        out.mkdir(parents=True, exist_ok=True)
        store.write_toml(out / "config.toml", tree)
        write_json(out / "run.json", s)
    t0 = time.perf_counter()
    if known is not None:
        nominal = known
    else:
        start = loop.screen(setup, a.screen)[0] if a.screen > 0 else None
        state = loop.initial_state(setup, start)
        for _ in range(steps):
            state = loop.advance(state, setup, a.lr, steps)
        nominal = _conclude(s, setup, state, False)[0][0]
    nd = nominal["design"]
    nd = np.array([nd["stiffness"], float(nd["count"]), nd["spacing"]])
    _say(
        write,
        f"optimize: nominal optimum k_e = {nd[0]:.6g} N/m, n = {int(nd[1])}, "
        f"Δl = {nd[2]:.6g} m, hard-mode J = {nominal['objective']:.5g} "
        f"({time.perf_counter() - t0:.0f} s); now {rsteps} steps on the {measure} of J over "
        f"{m} conditions",
    )

    def progress(i, v):
        _say(write, f"optimize: robust step {i}/{rsteps}: smooth {measure} of J = {v:.5g}")

    r = robust.optimise(setup, nd, c, measure, steps=rsteps, lr=a.lr, progress=progress)
    _say(write, f"optimize: scoring both designs in hard mode on {fresh.size} fresh conditions")
    ev = robust.evaluate(setup, np.stack([r["design"], nd]), fresh, measure, m)
    winner = loop.verify(setup, r["design"][None])
    if not write:
        print(f"process {jax.process_index()}: evaluated its share; process 0 writes {out}/")
        return 0
    k, n, sp = (float(v) for v in r["design"])
    params = dz.apply(setup.hard, dz.Design(k, n, sp))
    labels = ("nominal optimum", "Adam's best", "Adam's last", "n + 1", "n - 1")
    result = {
        "weight": float(a.weight),
        "objective": r["objective"],
        "design": {"stiffness": k, "count": int(round(n)), "spacing": sp},
        "nominal_J": float(winner.objective[0]),
        "metrics": _metrics_row(winner, 0, params),
        "robust": {
            "measure": str(measure),
            "samples": m,
            "seed": unc.seed,
            "keys": list(unc.keys),
            "contact": "hard",
            "status": mx.STATUS[r["status"]],
            "steps": len(r["history"]),
            "interrupted": r["interrupted"],
            "search_steps": r["search_steps"],
            "candidates": [
                {"label": lab, "design": dz.Design(*d).as_dict(), "objective": float(v)}
                for lab, d, v in zip(labels, r["candidates"], r["candidate_objectives"])
            ],
        },
        "nominal_optimum": {
            "design": nominal["design"],
            "objective": nominal["objective"],
            "robust_objective": float(r["candidate_objectives"][0]),
            "metrics": nominal["metrics"],
        },
        "evaluation": {
            "samples": fresh.size,
            "seed": unc.seed + robust.FRESH_SEED_OFFSET,
            "contact": "hard",
            "run": "full",
            "measure": str(measure),
            "robust_design": ev[0],
            "nominal_optimum": ev[1],
            "p90_J_margin": _margin(ev, "p90"),
            "mean_J_margin": _margin(ev, "mean"),
        },
    }
    own = with_slots(params, exact_slots(n))  # the design's own gaskets, not the padding
    store.write_toml(out / "best.toml", as_run(own) | {"uncertainty": cfg.values["uncertainty"]})
    write_json(out / "result.json", result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["step", "robust_objective_smooth", "stiffness", "count", "spacing"])
    w.writerows([[repr(float(v)) for v in row] for row in r["history"]])
    write_text(out / "robust_history.csv", buf.getvalue())
    e0, e1 = ev
    print(
        f"robust design: k_e = {k:.6g} N/m, n = {int(round(n))}, Δl = {sp:.6g} m; {measure} of "
        f"hard-mode J = {r['objective']:.5g} (nominal optimum {r['candidate_objectives'][0]:.5g})"
    )
    print(
        f"fresh sample of {fresh.size}: p90 J {e0['objective']['p90']:.5g} against the nominal "
        f"optimum's {e1['objective']['p90']:.5g}; mean {e0['objective']['mean']:.5g} against "
        f"{e1['objective']['mean']:.5g}"
    )
    print(f"wrote {out}/")
    return 0


def _read_nominal(folder: Path, weight: float) -> dict:
    """The nominal optimum of an earlier single-weight run in ``folder``."""
    path = folder / "result.json"
    if not path.is_file():
        raise ConfigError(f"--nominal {folder}: no result.json there")
    r = store.read_json(path)
    if "design" not in r or "robust" in r:
        raise ConfigError(f"--nominal {folder}: not a single-weight nominal run's result.json")
    if not math.isclose(float(r["weight"]), weight, abs_tol=1e-12):
        raise ConfigError(
            f"--nominal {folder}: its weight is {r['weight']:g}, not --weight {weight:g}"
        )
    return r


def _margin(ev, stat):
    a, b = ev[1]["objective"][stat], ev[0]["objective"][stat]
    return None if a is None or b is None else float(a - b)


def _resumes_graded(a) -> bool:
    """Whether ``--resume DIR`` names a graded run's folder."""
    path = None if a.resume is None else a.resume / "run.json"
    return path is not None and path.is_file() and store.read_json(path).get("layout") == "graded"


def _uncertainty(cfg: Config) -> un.Uncertainty:
    """The config's [uncertainty] table for --robust; one line where it names no key."""
    unc = un.of_config(cfg)
    if unc is None or not unc.distributions:
        raise ConfigError(
            "--robust: the config has no [uncertainty] table naming a key "
            '(e.g. "uuv.speed" = "uniform:0.5:2.0"; MODEL.md §13)'
        )
    return unc


def _graded_robust(cfg: Config, base, s: dict, fresh: bool = True):
    """The Robust of ``--layout graded --robust``: the config's [uncertainty] drawn on
    the run's own gasket slots, M search conditions and the fresh ones. ``cfg`` is the
    user's config, not the run's config.toml: that one holds the nominal trim, and each
    condition derives and trims from what the user left to derive. ``fresh`` False:
    the search conditions stand in for the fresh ones (a baseline that is not
    scored again)."""
    from optimize import graded

    unc = _uncertainty(cfg)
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


def _graded(a) -> int:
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
        _bad("--vibration-weight", a.vibration_weight, ">= 0")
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


def main(argv=None) -> int:
    setup_process()  # the application owns the process
    a = parser().parse_args(argv)
    try:
        _check_args(a)
        if a.evaluate:
            if a.weight is None:
                raise ConfigError("--weight: required with --evaluate (a number in [0, 1])")
            if a.distributed or any(
                v is not None for v in (a.coordinator, a.num_processes, a.process_id)
            ):
                raise ConfigError(
                    "--evaluate: runs in one process (no --coordinator, "
                    "--num-processes, --process-id, --distributed)"
                )
            return _evaluate(a)
        if a.resume is None and a.out is not None:
            check_out(a.out, a.force)  # in every process, before any joins the others
        if a.layout == "graded" or a.launch == "shaped" or _resumes_graded(a):
            return _graded(a)
        joined = join(a, "optimize")
        write = not joined or distributed.writes()
        try:
            return _robust(a, write) if a.robust is not None else _optimize(a, write)
        except batch.ProcessGroupLost as e:
            lost(f"optimize: error: lost the process group ({e}); {_then(a)}")
        except KeyboardInterrupt:
            if not joined:
                raise
            # one process finishes its run; across processes the others may be a step apart
            lost(f"optimize: interrupted; a run across processes stops at once; {_then(a)}")
    except ConfigError as e:
        print(f"optimize: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as e:
        print(f"optimize: error: {e}", file=sys.stderr)
        return EXIT_USAGE
