"""``sepjax fit-hydro``: the UUV's cl, cd, cm polynomials fitted to a CFD table
(MODEL.md §3)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sepjax import hydro
from sepjax.config import ConfigError


def add_parser(sub) -> None:
    fh = sub.add_parser("fit-hydro", help="fit the UUV's cl, cd, cm polynomials to a CFD table")
    fh.add_argument("table", type=Path, help="CSV with columns alpha_deg, cl, cd, cm")
    fh.add_argument("--degree", type=int, default=3, help="polynomial degree (default 3)")
    fh.add_argument("--json", action="store_true", help="print JSON with the fit's rms")
    fh.add_argument("--out", type=Path, help="folder for the data-against-fit plot")
    fh.set_defaults(func=command)


def command(args: argparse.Namespace) -> int:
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
        from sepjax.output import plots as pl

        args.out.mkdir(parents=True, exist_ok=True)
        pl.hydro_fit(args.out / "hydro_fit.png", hydro.read_table(args.table, hydro.UUV_COLUMNS), f)
    return 0
