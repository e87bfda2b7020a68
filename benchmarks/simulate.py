"""Benchmark of the default `sepjax simulate` rollout (2 s, 20 000 RK4 steps).

Not a test. Prints compile time and median run times, hard and smooth, and
the progress bar's cost as a ratio measured in the same process:
    python benchmarks/simulate.py [--repeat N]
"""

import argparse
import statistics
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import compiled_rollout, simulate  # noqa: E402
from sepjax.metrics import DEFAULT_TEMPERATURE  # noqa: E402


def timed(fn):
    t = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    for mode in ("smooth", "hard"):
        params, _ = prepare(Config.load(None, [f'sim.contact="{mode}"']))
        t0 = time.perf_counter()
        compiled_rollout.lower(params, tuple(jnp.asarray(v) for v in DEFAULT_TEMPERATURE)).compile()
        compile_s = time.perf_counter() - t0
        simulate(params)
        simulate(params, progress=True)
        plain, bar = [], []
        for _ in range(args.repeat):  # interleaved, so machine noise hits both alike
            plain.append(timed(lambda p=params: simulate(p)))
            bar.append(timed(lambda p=params: simulate(p, progress=True)))
        mp, mb = statistics.median(plain), statistics.median(bar)
        print(
            f"{mode:6s} compile {compile_s:.2f} s | rollout median {mp:.3f} s "
            f"(min {min(plain):.3f}) | with progress {mb:.3f} s, ratio {mb / mp:.3f}"
        )


if __name__ == "__main__":
    main()
