"""``sepjax simulate`` (one separation, its files and figures), ``sepjax trim``
(the constant-speed trim, MODEL.md §6) and ``simulate --check-dt``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from sepjax.case import prepare
from sepjax.commands.common import (
    EXIT_FAILED,
    EXIT_NUMERICAL,
    config_args,
    out_args,
    out_dir,
    warn_params,
)
from sepjax.config import Config
from sepjax.params import Params


def add_parsers(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate one separation and write its outputs")
    config_args(sim)
    out_args(sim)
    sim.add_argument(
        "--check-dt",
        action="store_true",
        help="run with sim.dt and sim.dt/2, print the change in every summary "
        "metric, write nothing",
    )
    sim.set_defaults(func=command)
    tr = sub.add_parser("trim", help="solve the constant-speed trim (MODEL.md §6)")
    config_args(tr)
    tr.add_argument("--json", action="store_true", help="print JSON")
    tr.set_defaults(func=trim_command)


def trim_command(args: argparse.Namespace) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = prepare(cfg)
    from sepjax.output.run_files import trim_dict

    t = trim_dict(params)
    if args.json:
        print(json.dumps(t))
    else:
        print(f"thrust           {t['thrust_N']:.6g} N")
        print(f"elevator moment  {t['elevator_moment_Nm']:.6g} N m")
        print(f"angle of attack  {t['alpha_deg']:.6g} deg")
    return 0


def check_dt(cfg: Config, params: Params) -> int:
    """Run dt and dt/2 and print each summary metric's change."""
    from sepjax import metrics as mx
    from sepjax.integrate import simulate

    dt = float(params.sim.dt)
    half, _ = prepare(cfg.with_values(sim={"dt": dt / 2}))
    print(f"sepjax: running sim.dt = {dt:g} s and {dt / 2:g} s", file=sys.stderr)
    s1, s2 = (mx.summary(simulate(p).metrics, p) for p in (params, half))
    rows = [(k, s1[k], s2[k]) for k in mx.SCALARS]
    for side in ("left", "right"):  # the largest change over the gaskets
        key = f"max_compression_{side}_mm"
        d = np.abs(np.subtract(s1[key], s2[key]))
        i = int(np.argmax(d))
        rows.append((f"{key}[{i + 1}]", s1[key][i], s2[key][i]))
    print(f"{'metric':<28s} {f'dt = {dt:g} s':>16s} {f'dt/2 = {dt / 2:g} s':>18s} {'change':>10s}")
    worst = (0.0, None)
    for k, a, b in rows:
        if a is None or b is None:
            print(f"{k:<28s} {str(a):>16s} {str(b):>18s} {'n/a':>10s}")
            continue
        rel = abs(a - b) / max(abs(b), 1e-300)
        worst = max(worst, (rel, k), key=lambda w: w[0])
        print(f"{k:<28s} {a:>16.6g} {b:>18.6g} {100 * rel:>9.3g}%")
    print(f"{'status':<28s} {s1['status']:>16s} {s2['status']:>18s}")
    if worst[1] is not None:
        print(
            f"largest change: {100 * worst[0]:.3g} % ({worst[1]}); halve sim.dt again "
            "if that is more than you can accept"
        )
    return 0


def command(args: argparse.Namespace) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = prepare(cfg)
    warn_params(params)
    if args.check_dt:
        return check_dt(cfg, params)
    out = out_dir(args.out, args.force)
    from sepjax.integrate import simulate
    from sepjax.output.run_files import write_run

    result = simulate(params, progress=True)
    m = result.metrics
    if not bool(result.ok):
        from sepjax import kinematics as kin

        y = np.asarray(m.last_finite_state)

        def vec(v):
            return np.array2string(v, precision=6, max_line_width=10**6)

        print(
            f"sepjax: numerical failure: the state is not finite at t = {float(m.nonfinite_time):.6g} s "
            f"(stage {int(m.last_finite_stage)}); last finite state at t = "
            f"{float(m.last_finite_time):.6g} s: q = {vec(kin.positions(y))}, qdot = {vec(kin.velocities(y))}; "
            "try a smaller sim.dt",
            file=sys.stderr,
        )
        return EXIT_NUMERICAL
    summary = write_run(out, result, params)
    warnings = compare_with_hard(out, summary, params) if params.sim.smooth else []
    if not args.no_plots:
        from sepjax.output import plots as pl
        from sepjax.output.run_files import trajectory_arrays

        pl.write_all(out, trajectory_arrays(result, params), params)
    print(report(summary, out, plots=not args.no_plots))
    for line in warnings:
        print(f"sepjax: warning: {line}", file=sys.stderr)
    if summary["valid"]:
        return 0
    for s in summary["strikes"]:
        print(f"sepjax: strike: {strike_line(s)}", file=sys.stderr)
    print(
        f"sepjax: failed separation (status {summary['status']}); the metrics in "
        f'{out}/summary.json are flagged "valid": false',
        file=sys.stderr,
    )
    return EXIT_FAILED


def compare_with_hard(out: Path, summary: dict, params) -> list[str]:
    """A smooth run is an approximation: run the same case in hard contact, add each
    scalar metric's relative difference to summary.json ("smooth_vs_hard"); returns a
    warning line for each beyond metrics.SMOOTH_HARD_WARN."""
    from sepjax import metrics as mx
    from sepjax.integrate import simulate
    from sepjax.output.files import write_record
    from sepjax.params import with_contact

    hard = with_contact(params, "hard")
    h = mx.summary(simulate(hard).metrics, hard)
    diffs = {k: mx.relative_difference(summary[k], h[k]) for k in mx.SCALARS}
    summary["smooth_vs_hard"] = diffs
    write_record(out / "summary.json", summary)
    lines = []
    for k, r in diffs.items():
        if r is not None and abs(r) > mx.SMOOTH_HARD_WARN:
            label, unit = mx.SCALAR_LABELS[k]
            lines.append(
                f"smooth contact reads {label} {summary[k]:.4g} {unit}, hard "
                f"{h[k]:.4g} {unit} ({100 * r:+.1f} %)"
            )
    return lines


def strike_line(s: dict) -> str:
    """One strike of ``metrics.strikes`` as a line: kind, time, side, station, what."""
    parts = [s["kind"]]
    if s["time_s"] is not None:
        parts.append(f"at t = {s['time_s']:.4f} s")
    if s.get("side"):
        parts.append(f"{s['side']} side")
    if s["x_m"] is not None:
        parts.append(f"tube station x = {s['x_m']:.3f} m")
    return ", ".join(parts) + f": {s['what']}"


def report(s: dict, out: Path, *, plots: bool) -> str:
    """The console lines of a written run's summary."""

    def fmt(v, unit):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g} {unit}"

    mode = {
        "hard": "hard (the paper's step switches, the reference)",
        "smooth": "smooth (the differentiable approximation; hard is the reference)",
    }
    failed = "" if s["valid"] else " (a failed separation: the metrics are flagged invalid)"
    return "\n".join(
        [
            f"wrote {out}/ (trajectory.npz, summary.json, config.toml{', plots' if plots else ''})",
            f"  contact                     {mode[s['contact']]}",
            f"  status                      {s['status']}{failed}",
            f"  sub-vehicle peak pitch      {fmt(s['pitch_sub_deg'], 'deg')}",
            f"  UUV peak pitch change       {fmt(s['pitch_uuv_deg'], 'deg')}",
            f"  peak combined wall load     {fmt(s['peak_load_N'], 'N')} (all gaskets on one wall)",
            f"  peak single-gasket force    {fmt(s['peak_gasket_force_N'], 'N')}",
            f"  vibration load (RMS)        {fmt(s['vibration_load_N'], 'N')} "
            "(high-passed wall force, larger wall)",
            f"  exit time / speed           {fmt(s['exit_time_s'], 's')} / "
            f"{fmt(s['exit_speed_mps'], 'm/s')}",
            f"  min clearance               {fmt(s['min_clearance_mm'], 'mm')}",
        ]
    )
