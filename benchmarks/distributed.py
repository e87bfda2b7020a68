"""Sweep throughput: one process over two XLA host devices against two processes
of one device each (``--coordinator`` on loopback), same points. With
``--pareto K``, the optimiser's Pareto front of K weights instead, also on one
process of one device (how it ran before its batches were spread).

Not a test. Each setting runs the same command twice with its own fresh
compilation cache; the second run's wall time excludes most compilation. The
commands' XLA:CPU settings apply in all (``sepjax.xla_cpu``):
    python benchmarks/distributed.py [--points N] [--chunk C] [--json FILE]
    python benchmarks/distributed.py --pareto K [--steps S] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sweep_args(n_points: int, chunk: int) -> list[str]:
    k = [f"{2.5e5 * (1 + 3 * i / (n_points - 1)):.6g}" for i in range(n_points)]
    return [
        "sweep",
        "--grid",
        "gaskets.stiffness=" + ",".join(k),
        "--chunk",
        str(chunk),
        "--no-plots",
        "--set",
        'sim.contact="hard"',
    ]


def pareto_args(k: int, steps: int) -> list[str]:
    return ["--pareto", str(k), "--steps", str(steps), "--no-plots"]


def run(setting: str, args: list[str], out: Path, cache: Path, module: str = "sepjax") -> float:
    env = dict(os.environ, SEPJAX_CACHE_DIR=str(cache))
    env.pop("XLA_FLAGS", None)
    cmd = [sys.executable, "-m", module, *args, "--out", str(out), "--force"]
    t = time.perf_counter()
    if setting.startswith("1 process"):
        if setting == "1 process × 2 devices":
            env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
        subprocess.run(cmd, env=env, check=True, capture_output=True)
    else:
        port = free_port()
        procs = [
            subprocess.Popen(
                [
                    *cmd,
                    "--coordinator",
                    f"127.0.0.1:{port}",
                    "--num-processes",
                    "2",
                    "--process-id",
                    str(i),
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            for i in range(2)
        ]
        if any(p.wait(timeout=1800) for p in procs):
            raise SystemExit(f"{setting}: a process failed")
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--chunk", type=int, default=16)
    ap.add_argument("--pareto", type=int, metavar="K", help="time python -m optimize --pareto K")
    ap.add_argument("--steps", type=int, default=10, help="with --pareto: Adam steps")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    settings = ["1 process × 2 devices", "2 processes × 1 device"]
    if a.pareto:
        module, args, unit, count = "optimize", pareto_args(a.pareto, a.steps), "weights", a.pareto
        settings.insert(0, "1 process × 1 device")
        res = {"pareto": a.pareto, "steps": a.steps, "case": "default"}
    else:
        module, args, unit, count = "sepjax", sweep_args(a.points, a.chunk), "points", a.points
        res = {"points": a.points, "chunk": a.chunk, "case": "default, hard contact"}
    res["date"] = time.strftime("%Y-%m-%d")
    with tempfile.TemporaryDirectory() as tmp:
        for setting in settings:
            cache = Path(tmp) / f"cache{len(res)}"
            cold = run(setting, args, Path(tmp) / "out", cache, module)
            warm = run(setting, args, Path(tmp) / "out", cache, module)
            res[setting] = {"cold_s": cold, "warm_s": warm, f"{unit}_per_s_warm": count / warm}
            print(
                f"{setting}: {cold:.1f} s cold, {warm:.1f} s with its programs cached, "
                f"{count / warm:.2f} {unit}/s",
                flush=True,
            )
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
