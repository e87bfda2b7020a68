"""The ``sepjax`` command: ``simulate`` and ``trim``."""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import sys
from pathlib import Path

import numpy as np

from sepjax.config import Config, ConfigError

EXIT_USAGE, EXIT_NUMERICAL = 2, 3


def _common(p: argparse.ArgumentParser):
    p.add_argument("config", nargs="?", help="TOML config file (default: the paper case)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=VALUE", help="override one config key (repeatable)")  # fmt: skip


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sepjax", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="simulate one separation and write its outputs")
    _common(sim)
    sim.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    sim.add_argument("--force", action="store_true", help="write into a non-empty --out")
    sim.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    tr = sub.add_parser("trim", help="solve the constant-speed trim (MODEL.md §6)")
    _common(tr)
    tr.add_argument("--json", action="store_true", help="print JSON")
    return ap


def _out_dir(out: Path | None, force: bool) -> Path:
    if out is None:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / stamp
        i = 1
        while out.exists():
            out = Path("runs") / f"{stamp}-{i}"
            i += 1
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ConfigError(f"--out {out}: folder is not empty (use --force to write into it)")
    return out


def _trim_cmd(args) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = cfg.params()
    from sepjax.io import trim_dict

    t = trim_dict(params)
    if args.json:
        print(json.dumps(t))
    else:
        print(f"thrust           {t['thrust_N']:.6g} N")
        print(f"elevator moment  {t['elevator_moment_Nm']:.6g} N m")
        print(f"angle of attack  {t['alpha_deg']:.6g} deg")
    return 0


def _simulate_cmd(args) -> int:
    cfg = Config.load(args.config, args.overrides)
    params, _ = cfg.params()
    out = _out_dir(args.out, args.force)
    from sepjax.integrate import simulate
    from sepjax.io import write_run

    result = simulate(params, progress=True)
    m = result.metrics
    if not bool(result.ok):
        y = np.asarray(m.last_finite_state)

        def vec(v):
            return np.array2string(v, precision=6, max_line_width=10**6)

        print(
            f"sepjax: numerical failure: the state is not finite at t = {float(m.nonfinite_time):.6g} s "
            f"(stage {int(m.last_finite_stage)}); last finite state at t = "
            f"{float(m.last_finite_time):.6g} s: q = {vec(y[:6])}, qdot = {vec(y[6:])}; "
            "try a smaller sim.dt",
            file=sys.stderr,
        )
        return EXIT_NUMERICAL
    summary = write_run(out, result, params, plots=not args.no_plots)
    for s in summary["strikes"]:
        when = "" if s["time_s"] is None else f" at t = {s['time_s']:.4f} s"
        print(f"sepjax: warning: {s['kind']}{when}: {s['what']}", file=sys.stderr)
    _report(summary, out)
    return 0


def _report(s: dict, out: Path):
    def fmt(v, unit):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.4g} {unit}"

    print(f"wrote {out}/ (trajectory.npz, summary.json, config.toml, plots)")
    print(f"  sub-vehicle peak pitch  {fmt(s['pitch_sub_deg'], 'deg')}")
    print(f"  UUV peak pitch change   {fmt(s['pitch_uuv_deg'], 'deg')}")
    print(f"  peak gasket load        {fmt(s['peak_load_N'], 'N')}")
    print(
        f"  exit time / speed       {fmt(s['exit_time_s'], 's')} / {fmt(s['exit_speed_mps'], 'm/s')}"
    )
    print(f"  min clearance           {fmt(s['min_clearance_mm'], 'mm')}")


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.command == "trim":
            return _trim_cmd(args)
        return _simulate_cmd(args)
    except ConfigError as e:
        print(f"sepjax: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("sepjax: interrupted; files already written are complete", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
