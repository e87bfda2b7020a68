"""Where the smooth rollout's extra time goes: smooth contact with its logistic
steps swapped for cheaper ones, on the commands' XLA:CPU path (``sepjax.xla_cpu``).

Not a test, and the swapped variants are not the model: they only attribute the
time. Each variant runs in its own child, alternately, for ``--rounds`` rounds;
medians of 7 timed forward rollouts of the default case per child:
    python benchmarks/smooth_cost.py [--rounds 2]

smooth            the model (MODEL.md §6: logistic steps σ(z/w), softplus clamps)
hard              hard contact
smooth-hardsteps  smooth mode, every logistic step replaced by the unit step
smooth-rational   smooth mode, σ replaced by 1/2 + x/(2(1 + |x|)) (no exp)
smooth-hardclamp  smooth mode, the softplus clamps replaced by hard ones
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
from pathlib import Path

VARIANTS = ("smooth", "hard", "smooth-hardsteps", "smooth-rational", "smooth-hardclamp")

CHILD = """
import statistics, sys, time
sys.path.insert(0, {root!r})
from sepjax import xla_cpu
xla_cpu.configure()
import jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from sepjax import geometry as geo, integrate
from sepjax.case import prepare
from sepjax.config import Config
variant = {variant!r}
step, clamp = geo.step, geo.clamp
if variant == "smooth-rational":
    def rational(z, width, smooth):
        x = z / width
        return 0.5 + 0.5 * x / (1.0 + jnp.abs(x)) if smooth else step(z, width, smooth)
    geo.step = rational
elif variant == "smooth-hardsteps":
    geo.step = lambda z, width, smooth: step(z, width, False)
elif variant == "smooth-hardclamp":
    geo.clamp = lambda x, lo, hi, width, smooth: clamp(x, lo, hi, width, False)
contact = "hard" if variant == "hard" else "smooth"
base, _ = prepare(Config.load(None, [f'sim.contact="{{contact}}"']))
assert xla_cpu.small_loops_active()
run = jax.jit(lambda q: integrate.rollout(q).metrics).lower(base).compile()
jax.block_until_ready(run(base))
ts = []
for _ in range(7):
    t = time.perf_counter()
    m = jax.block_until_ready(run(base))
    ts.append(time.perf_counter() - t)
print(statistics.median(ts), float(m.pitch_sub), float(m.peak_load))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args()
    root = str(Path(__file__).resolve().parent.parent)
    times = {v: [] for v in VARIANTS}
    out = {}
    for _ in range(a.rounds):
        for v in VARIANTS:
            code = CHILD.format(root=root, variant=v)
            r = subprocess.run(
                [sys.executable, "-c", code],
                capture_output=True,
                text=True,
                check=True,
                env={"JAX_ENABLE_COMPILATION_CACHE": "false", "PATH": ""},
            )
            t, pitch, load = (float(x) for x in r.stdout.split())
            times[v].append(t)
            out[v] = (pitch, load)
    ref = statistics.median(times["smooth"])
    for v in VARIANTS:
        t = statistics.median(times[v])
        pitch, load = out[v]
        print(
            f"{v:17s} {t:.4f} s  ({t / ref:.2f} × smooth)  pitch_sub {pitch:.5f} rad, "
            f"peak load {load:.1f} N"
        )


if __name__ == "__main__":
    main()
