"""Graded layouts against uniform ones, and the time to a graded design.

    python benchmarks/graded.py [--json FILE] [--steps N]

On the default case at w = 0.5, each run a fresh process of
``python -m optimize ... --no-plots`` as a user runs it (start-up and
compilation included), every J the hard-mode J of the verified design
(MODEL.md §9), normalised by the config's own layout:

* the uniform optimiser without limits and under ``min_clearance_mm = 10``;
* graded layouts at the issue's three settings: n = 20 with the stiffnesses
  free and the positions fixed; everything free under ``min_clearance_mm =
  10``; everything free without limits;
* the last one again with its programs cached: cold and warm time to a design.

Every cold run gets an empty compilation cache of its own (``SEPJAX_CACHE_DIR``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CASES = {  # name: (layout, [design] table lines)
    "uniform": ("uniform", []),
    "uniform, min clearance 10 mm": ("uniform", ["min_clearance_mm = 10"]),
    "graded, n = 20, stiffness only": ("graded", ['vary = ["stiffness"]', "count = 20"]),
    "graded, min clearance 10 mm": ("graded", ["min_clearance_mm = 10"]),
    "graded": ("graded", []),
}


def run(name: str, work: Path, cache: Path, steps: int | None) -> dict:
    """One optimiser run in a fresh process: wall time [s] and its result.json's J."""
    layout, lines = CASES[name]
    cfg = work / f"{abs(hash(name))}.toml"
    cfg.write_text("[design]\n" + "".join(f"{line}\n" for line in lines))
    out = work / f"out-{abs(hash(name))}-{time.monotonic_ns()}"
    argv = [
        sys.executable,
        "-m",
        "optimize",
        str(cfg),
        "--weight",
        "0.5",
        "--layout",
        layout,
        "--out",
        str(out),
        "--no-plots",
    ]
    if steps is not None:
        argv += ["--steps", str(steps)]
    env = os.environ | {"SEPJAX_CACHE_DIR": str(cache)}
    t0 = time.perf_counter()
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{name}: exit {done.returncode}\n{done.stderr[-2000:]}")
    r = json.loads((out / "result.json").read_text())
    if layout == "uniform":
        return {
            "wall_s": wall,
            "objective": r["objective"],
            "design": r["design"],
            "min_clearance_mm": r["metrics"]["min_clearance_mm"],
        }
    g = r["graded"]["table"]
    return {
        "wall_s": wall,
        "objective": g["objective"],
        "best_uniform_objective": r["best_uniform"]["table"]["objective"],
        "graded_over_uniform": r["graded_over_uniform"],
        "min_clearance_mm": g["min_clearance_mm"],
        "steps": r["steps"],
        "peak_gasket_force_N": g["peak_gasket_force_N"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "graded.json")
    ap.add_argument("--steps", type=int, help="Adam steps of every run (default: each its own)")
    a = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in CASES:
            cache = work / f"cache-{abs(hash(name))}"
            rows[name] = run(name, work, cache, a.steps)
            print(
                f"{name:34s} J = {rows[name]['objective']:.4f}  {rows[name]['wall_s']:6.1f} s cold",
                flush=True,
            )
            if name == "graded":
                warm = run(name, work, cache, a.steps)
                rows[name]["warm_wall_s"] = warm["wall_s"]
                print(f"{'':34s} {warm['wall_s']:6.1f} s warm", flush=True)
    ratios = {
        "graded, min clearance 10 mm / uniform optimiser under it": (
            rows["graded, min clearance 10 mm"]["objective"]
            / rows["uniform, min clearance 10 mm"]["objective"]
        ),
        "graded / uniform optimiser": rows["graded"]["objective"] / rows["uniform"]["objective"],
        "graded n = 20 / best uniform k at n = 20": rows["graded, n = 20, stiffness only"][
            "graded_over_uniform"
        ],
    }
    for k, v in ratios.items():
        print(f"{k}: {v:.3f}")
    a.json.write_text(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "cores": os.cpu_count(),
                "runs": rows,
                "ratios": ratios,
            },
            indent=2,
        )
        + "\n"
    )


if __name__ == "__main__":
    main()
