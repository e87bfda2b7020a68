"""The ``sepjax`` command: ``simulate``, ``trim``, ``sweep``, ``reproduce``, ``fit-hydro``,
``calibrate``, ``sensitivity``."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import sys
from collections import Counter
from pathlib import Path

import jax
import numpy as np

from sepjax import xla_cpu
from sepjax.case import prepare
from sepjax.config import Config, ConfigError
from sepjax.files import clear_written
from sepjax.keys import must

# Exit statuses beyond 0 (a valid separation) and 1 (a bug): bad input, a
# non-finite rollout, a failed separation (a strike or no exit; README "Exit status").
EXIT_USAGE, EXIT_NUMERICAL, EXIT_FAILED = 2, 3, 4
# A distributed run's process group could not be joined or lost a process.
EXIT_LOST = 5


FORCE_HELP = "remove the files sepjax wrote in a non-empty --out before, then write there"

# The persistent XLA compilation cache: a program compiled once on this machine
# is read back in later runs (README, "Compilation cache").
CACHE_ENV = "SEPJAX_CACHE_DIR"
CACHE_OFF = ("", "0", "off", "none")


def cache_dir() -> Path | None:
    """The compilation cache folder for sepjax's commands, or None when off:
    $SEPJAX_CACHE_DIR ('' or 'off' turns it off), else JAX's own
    $JAX_COMPILATION_CACHE_DIR when set, else $XDG_CACHE_HOME/sepjax/xla
    (~/.cache/sepjax/xla)."""
    if CACHE_ENV in os.environ:
        v = os.environ[CACHE_ENV].strip()
        return None if v.lower() in CACHE_OFF else Path(v).expanduser()
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    home = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(home) / "sepjax" / "xla"


def setup_process() -> None:
    """What sepjax's commands set in the process they own: XLA:CPU's small-loop
    path (``xla_cpu``, before the first computation), float64 and the cache."""
    xla_cpu.configure()
    jax.config.update("jax_enable_x64", True)
    d = cache_dir()
    if d is not None:
        jax.config.update("jax_compilation_cache_dir", str(d))
        if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
            # every program of noticeable cost; a rollout takes 4–15 s to compile
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)


def config_args(p: argparse.ArgumentParser):
    """The CONFIG argument and --set overrides every command takes."""
    p.add_argument("config", nargs="?", help="TOML config file (default: the paper case)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config key (repeatable)",
    )


def distributed_args(p: argparse.ArgumentParser, what: str = "the sweep"):
    g = p.add_argument_group("across processes and hosts (README, 'Across processes and hosts')")
    g.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="process 0's address; every process runs the same command",
    )
    g.add_argument("--num-processes", type=int, metavar="N", help=f"processes in {what}")
    g.add_argument("--process-id", type=int, metavar="I", help="this process, 0 .. N-1")
    g.add_argument(
        "--distributed",
        action="store_true",
        help="join with the address, count and id read from the cluster's "
        "environment (SLURM, Open MPI, …)",
    )


def join(args, prog: str = "sepjax") -> bool:
    """Join the process group ``distributed_args`` named; False when none is."""
    named = (args.coordinator, args.num_processes, args.process_id)
    if not args.distributed and all(v is None for v in named):
        return False
    from sepjax import distributed

    try:
        group = distributed.Group(*named)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if args.out is None and args.resume is None:
        raise ConfigError(
            "--out: required across processes (every process names the same "
            "folder, on storage every process can read)"
        )
    try:
        distributed.start(group)
    except distributed.JoinError as e:
        lost(f"{prog}: error: {e}")
    return True


def lost(line: str):
    """Print ``line`` and end the process at once: JAX's own shutdown would wait
    for the lost process at a barrier and then abort with a stack trace."""
    print(line, file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(EXIT_LOST)


def parser() -> argparse.ArgumentParser:
    from sepjax import __version__

    ap = argparse.ArgumentParser(
        prog="sepjax",
        description="Simulate a sub-vehicle's launch from a UUV's vertical tube lined with "
        "elastic gaskets (the model: MODEL.md in the repository).",
        epilog="exit status: 0 a valid separation, 2 bad input, 3 the state went non-finite, "
        "4 a failed separation (a strike or no exit; the outputs are still written, flagged)",
    )
    ap.add_argument("--version", action="version", version=f"sepjax {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="simulate one separation and write its outputs")
    config_args(sim)
    sim.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    sim.add_argument("--force", action="store_true", help=FORCE_HELP)
    sim.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    sim.add_argument(
        "--check-dt",
        action="store_true",
        help="run with sim.dt and sim.dt/2, print the change in every summary "
        "metric, write nothing",
    )
    tr = sub.add_parser("trim", help="solve the constant-speed trim (MODEL.md §6)")
    config_args(tr)
    tr.add_argument("--json", action="store_true", help="print JSON")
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
    sw.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    sw.add_argument("--force", action="store_true", help=FORCE_HELP)
    sw.add_argument("--resume", type=Path, metavar="DIR", help="continue the sweep in DIR")
    sw.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    distributed_args(sw)
    fh = sub.add_parser("fit-hydro", help="fit the UUV's cl, cd, cm polynomials to a CFD table")
    fh.add_argument("table", type=Path, help="CSV with columns alpha_deg, cl, cd, cm")
    fh.add_argument("--degree", type=int, default=3, help="polynomial degree (default 3)")
    fh.add_argument("--json", action="store_true", help="print JSON with the fit's rms")
    fh.add_argument("--out", type=Path, help="folder for the data-against-fit plot")
    rp = sub.add_parser("reproduce", help="the paper's case studies (§4.2, §4.3), hard mode")
    config_args(rp)
    rp.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    rp.add_argument("--force", action="store_true", help=FORCE_HELP)
    rp.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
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
    ca.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    ca.add_argument("--force", action="store_true", help=FORCE_HELP)
    ca.add_argument("--no-plots", action="store_true", help="skip fit.png")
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
    se.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    se.add_argument("--force", action="store_true", help=FORCE_HELP)
    se.add_argument("--json", action="store_true", help="print sensitivity.json to stdout")
    se.add_argument("--no-plots", action="store_true", help="skip the tornado plots")
    return ap


def out_dir(out: Path | None, force: bool) -> Path:
    if out is None:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / stamp
        i = 1
        while out.exists():
            out = Path("runs") / f"{stamp}-{i}"
            i += 1
    check_out(out, force)
    if out.is_dir() and any(out.iterdir()):
        clear_written(out)
    return out


def check_out(out: Path, force: bool) -> None:
    """ConfigError unless ``out`` can be written: absent, an empty folder, or
    ``force``. Changes nothing (every process of a distributed run checks)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ConfigError(
            f"--out {out}: folder is not empty (--force removes what sepjax wrote there "
            "before and writes into it)"
        )


def _trim_cmd(args) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = prepare(cfg)
    from sepjax.io import trim_dict

    t = trim_dict(params)
    if args.json:
        print(json.dumps(t))
    else:
        print(f"thrust           {t['thrust_N']:.6g} N")
        print(f"elevator moment  {t['elevator_moment_Nm']:.6g} N m")
        print(f"angle of attack  {t['alpha_deg']:.6g} deg")
    return 0


def _warn_coarse(params):
    """The warnings a config's Params may earn: a coarse step, a nose out of the tube."""
    from sepjax.params import coarse_step, nose_out_warning

    for msg in (coarse_step(params), nose_out_warning(params)):
        if msg is not None:
            print(f"sepjax: warning: {msg}", file=sys.stderr)


def _check_dt_cmd(cfg, params) -> int:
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


def _simulate_cmd(args) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = prepare(cfg)
    _warn_coarse(params)
    if args.check_dt:
        return _check_dt_cmd(cfg, params)
    out = out_dir(args.out, args.force)
    from sepjax.integrate import simulate
    from sepjax.io import write_run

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
    warnings = _compare_with_hard(out, summary, params) if params.sim.smooth else []
    if not args.no_plots:
        from sepjax import plots as pl
        from sepjax.io import trajectory_arrays

        pl.write_all(out, trajectory_arrays(result, params), params)
    _report(summary, out, plots=not args.no_plots)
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


def _compare_with_hard(out: Path, summary: dict, params) -> list[str]:
    """A smooth run is an approximation: run the same case in hard contact, add each
    scalar metric's relative difference to summary.json ("smooth_vs_hard"); returns a
    warning line for each beyond metrics.SMOOTH_HARD_WARN."""
    from sepjax import metrics as mx
    from sepjax.files import write_json
    from sepjax.integrate import simulate
    from sepjax.params import with_contact

    hard = with_contact(params, "hard")
    h = mx.summary(simulate(hard).metrics, hard)
    diffs = {k: mx.relative_difference(summary[k], h[k]) for k in mx.SCALARS}
    summary["smooth_vs_hard"] = diffs
    write_json(out / "summary.json", summary)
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


def _report(s: dict, out: Path, *, plots: bool):
    def fmt(v, unit):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g} {unit}"

    mode = {
        "hard": "hard (the paper's step switches, the reference)",
        "smooth": "smooth (the differentiable approximation; hard is the reference)",
    }
    print(f"wrote {out}/ (trajectory.npz, summary.json, config.toml{', plots' if plots else ''})")
    print(f"  contact                     {mode[s['contact']]}")
    print(
        f"  status                      {s['status']}"
        f"{'' if s['valid'] else ' (a failed separation: the metrics are flagged invalid)'}"
    )
    print(f"  sub-vehicle peak pitch      {fmt(s['pitch_sub_deg'], 'deg')}")
    print(f"  UUV peak pitch change       {fmt(s['pitch_uuv_deg'], 'deg')}")
    print(f"  peak combined wall load     {fmt(s['peak_load_N'], 'N')} (all gaskets on one wall)")
    print(f"  peak single-gasket force    {fmt(s['peak_gasket_force_N'], 'N')}")
    print(
        f"  vibration load (RMS)        {fmt(s['vibration_load_N'], 'N')} "
        "(high-passed wall force, larger wall)"
    )
    print(
        f"  exit time / speed           {fmt(s['exit_time_s'], 's')} / "
        f"{fmt(s['exit_speed_mps'], 'm/s')}"
    )
    print(f"  min clearance               {fmt(s['min_clearance_mm'], 'mm')}")


def _sweep_cmd(args) -> int:
    from sepjax import batch, distributed, sweep

    if args.resume is not None and not (args.resume / "sweep.json").is_file():
        raise ConfigError(f"--resume {args.resume}: no sweep.json there")
    joined = join(args)
    write = not joined or distributed.writes()
    folder = args.resume if args.resume is not None else args.out
    try:
        return _sweep_points(args, sweep, write)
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


def _sweep_points(args, sweep, write) -> int:
    if args.resume is not None:
        cfg = Config.load(args.resume / "base.toml")
        table = sweep.run(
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
        points = sweep.sample_points(
            [sweep.parse_vary(v) for v in args.vary], args.samples, args.seed
        )
    else:
        points = sweep.grid_points([sweep.parse_grid(g) for g in args.grid])
    cfg = Config.load(args.config, args.overrides)
    params_list = sweep.build(cfg, points)  # a bad key or value fails here, before any output
    from sepjax.params import coarse_step, nose_out_warning

    for check in (coarse_step, nose_out_warning):
        found = [m for m in map(check, params_list) if m is not None]
        if found:
            print(
                f"sepjax: warning: {len(found)} of {len(points)} points: {found[0]}",
                file=sys.stderr,
            )
    if not write:  # process 0 checks, clears and fills the folder
        table = sweep.run(
            cfg, points, args.out, chunk=args.chunk, params_list=params_list, write=False
        )
        return _sweep_done(table, args.out, write)
    out = out_dir(args.out, args.force)
    out.mkdir(parents=True, exist_ok=True)
    import tomli_w

    from sepjax.files import write_text

    base = {sec: dict(t) for sec, t in cfg.values.items()}
    table = base.get("sub", {}).get("normal_coefficient_table")
    if table is not None:  # resume reads base.toml from DIR: keep the table findable
        base["sub"]["normal_coefficient_table"] = str((cfg.base_dir / table).resolve())
    write_text(out / "base.toml", tomli_w.dumps(base))
    table = sweep.run(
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


def _fit_hydro_cmd(args) -> int:
    from sepjax import hydro

    try:
        f = hydro.fit(args.table, args.degree)
    except hydro.TableError as e:
        raise ConfigError(str(e)) from None
    if args.json:
        print(json.dumps(f))
    else:
        print(f"# fitted to {args.table} (degree {args.degree}, α in rad)")
        print("[uuv]")
        for c in ("cl", "cd", "cm"):
            print(f"{c} = [{', '.join(repr(x) for x in f[c])}]  # rms {f['rms'][c]:.3g}")
    if args.out is not None:
        from sepjax import plots as pl

        args.out.mkdir(parents=True, exist_ok=True)
        pl.hydro_fit(args.out / "hydro_fit.png", hydro.read_table(args.table, hydro.UUV_COLUMNS), f)
    return 0


def _reproduce_cmd(args) -> int:
    from sepjax import reproduce

    cfg = Config.load(args.config, args.overrides)
    out = out_dir(args.out, args.force)
    r = reproduce.run(cfg, out, plots=not args.no_plots)
    print("six runs in hard contact (the paper's step switches), the paper's Cases 1 and 2:")
    for f in r["findings"]:
        print(f"  {f['verdict']:>13s}: {f['claim']}")
    a = r["agreement"]
    print(
        f"  Table 3, n = {a['count']}: {a['within_30']} of 6 cells within ±30 % of the paper, "
        f"{a['within_50']} within ±50 %"
    )
    print(f"wrote {out}/ (summary.csv, table3.csv, report.md, figures)")
    return 0


def _calibrate_cmd(args) -> int:
    from sepjax import calibrate

    spec = calibrate.load(args.targets)
    cfg = Config.load(args.config, args.overrides)
    calibrate.case_params(cfg, spec, search=False, contact="hard")  # bad input fails here
    out = out_dir(args.out, args.force)
    result = calibrate.fit(cfg, spec)
    calibrate.write(out, cfg, spec, result, plots=not args.no_plots)
    for t in result["targets"]:
        print(
            f"  {t['metric']:<26s} {t['set']}: target {t['value']:.4g}, fit {t['hard']:.4g} (hard)"
        )
    for c in result["constraints"]:
        g, t = (" ".join(str(v) for v in side.values()) for side in (c["greater"], c["than"]))
        print(f"  {g} > {t}: {'holds' if c['holds_hard'] else 'does not hold'}")
    print("  " + ", ".join(f"{k} = {v:.5g}" for k, v in result["params"].items()))
    if result["active_bounds"]:
        print(f"  at a bound: {', '.join(result['active_bounds'])}")
    print(f"wrote {out}/ (fit.json, calibrated.toml, fit.png)")
    return 0


def _sensitivity_cmd(args) -> int:
    from sepjax import metrics as mx
    from sepjax import sensitivity

    cfg = Config.load(args.config, args.overrides)
    prepare(cfg)  # bad input fails here, before any output
    out = out_dir(args.out, args.force)
    print(f"sepjax: differentiating {len(mx.SCALARS)} metrics in forward mode", file=sys.stderr)
    r = sensitivity.run(cfg)
    sensitivity.write(out, r, plots=not args.no_plots)
    if args.json:
        print(json.dumps(sensitivity.public(r)))
    else:
        print(
            "elasticities in smooth contact, the three largest of the keys you set "
            "(derived keys: sensitivity.csv)"
        )
        for m in mx.SCALARS:
            best = ", ".join(f"{k} {e:+.3g}" for k, e in sensitivity.top(r, m, 3))
            print(f"  {m:<22s} {best}")
    for line in sensitivity.smooth_hard_warnings(r):
        print(f"sepjax: warning: {line}", file=sys.stderr)
    if r["status"] != "ok":
        print(
            f"sepjax: warning: the smooth-mode run is not a valid separation (status "
            f"{r['status']}); its derivatives describe a failed launch",
            file=sys.stderr,
        )
    print(
        f"wrote {out}/ (sensitivity.csv, sensitivity.json"
        f"{', tornado plots' if not args.no_plots else ''})",
        file=sys.stderr if args.json else sys.stdout,
    )
    return 0


def main(argv=None) -> int:
    setup_process()  # the application owns the process
    args = parser().parse_args(argv)
    try:
        if args.command == "trim":
            return _trim_cmd(args)
        if args.command == "sweep":
            return _sweep_cmd(args)
        if args.command == "reproduce":
            return _reproduce_cmd(args)
        if args.command == "fit-hydro":
            return _fit_hydro_cmd(args)
        if args.command == "calibrate":
            return _calibrate_cmd(args)
        if args.command == "sensitivity":
            return _sensitivity_cmd(args)
        return _simulate_cmd(args)
    except ConfigError as e:
        print(f"sepjax: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("sepjax: interrupted; files already written are complete", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
