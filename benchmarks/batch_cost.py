"""Where a vmapped batch spends its time: the cost per sample and RK4 step.

    python benchmarks/batch_cost.py [--rounds N] [--json FILE]

One XLA device, the default case under ``benchmarks.peers.PEER_CASE`` (the
equations the numba loop has) cut to 1.0 s (10 000 RK4 steps, past the exit), through
``sepjax.batch.evaluate`` on the commands' XLA:CPU path (``sepjax.xla_cpu``;
a batch stays on XLA's per-kernel path there). For hard and smooth contact:
chunks of 8, 32 and 128 samples with 40 gasket slots (every layout's padding
until exact slots), and a chunk of 128 with exactly the 20 real slots (the
default since). Each
variant is compiled first, then timed in alternating rounds (the best of two
calls per round, the median over rounds). A straight line through the
40-slot chunks of 32 and 128 (a chunk of 8 may fall under the small-loop
threshold and run as one function), time per chunk-step = a + b · chunk,
splits the cost into a
fixed part a (kernel dispatch, paid once per kernel whatever the chunk) and a
part b per sample. The numba loop (one core, the same case) is timed in the
same rounds. Needs the `bench` extra.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

from benchmarks.peers import PEER_CASE  # noqa: E402
from sepjax import batch, xla_cpu  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import initial_state  # noqa: E402

CASE = (*PEER_CASE, "sim.duration=1.0")
VARIANTS = [
    (mode, slots, chunk)
    for mode in ("hard", "smooth")
    for slots, chunk in ((40, 8), (40, 32), (40, 128), (20, 128))
]


def stacked(mode, slots, chunk):
    return batch.stack(
        [
            prepare(
                Config.load(
                    None,
                    [
                        *CASE,
                        f'sim.contact="{mode}"',
                        f"gaskets.max_count={slots}",
                        f"gaskets.stiffness={5e5 * (1 + 0.5 * i / chunk)}",
                    ],
                )
            )[0]
            for i in range(chunk)
        ]
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    xla_cpu.configure()
    from benchmarks.peers import numba_model as nm

    dev = jax.devices()[:1]
    inputs = {v: stacked(*v) for v in VARIANTS}
    for v, s in inputs.items():  # compile (and check every sample stays finite)
        assert bool(np.all(batch.evaluate(s, chunk=v[2], devices=dev).ok)), v
    p = prepare(Config.load(None, list(CASE)))[0]
    n_steps, dt = int(p.sim.n_steps), float(p.sim.dt)
    k0 = round(float(p.launch.time) / dt)
    k1 = round(float(p.launch.time + p.launch.duration) / dt)
    packed, y0 = nm.pack(p), np.asarray(initial_state(p))

    def numba_run():
        return nm.rollout(y0, dt, n_steps, k0, k1, 10, *packed)

    numba_run()

    def best_of_two(fn):
        ts = []
        for _ in range(2):
            t = time.perf_counter()
            jax.block_until_ready(fn())
            ts.append(time.perf_counter() - t)
        return min(ts)

    times: dict = {v: [] for v in VARIANTS}
    times["numba"] = []
    for r in range(a.rounds):
        for v in VARIANTS:
            times[v].append(
                best_of_two(
                    lambda s=inputs[v], c=v[2]: batch.evaluate(s, chunk=c, devices=dev).status
                )
            )
        times["numba"].append(best_of_two(numba_run))
        print(f"round {r + 1}/{a.rounds} done", file=sys.stderr)

    ns = {}  # ns per sample-step
    print(f"{n_steps} RK4 steps; ns per sample and step (median of {a.rounds} rounds), one device")
    print(f"{'contact':8s} {'slots':>5s} {'chunk':>6s} {'ns/sample-step':>15s} {'× numba':>8s}")
    numba_ns = statistics.median(times["numba"]) / n_steps * 1e9
    for v in VARIANTS:
        ns[v] = statistics.median(times[v]) / n_steps / v[2] * 1e9
        print(f"{v[0]:8s} {v[1]:5d} {v[2]:6d} {ns[v]:15.0f} {ns[v] / numba_ns:8.2f}")
    print(f"{'numba':8s} {'20':>5s} {'1':>6s} {numba_ns:15.0f} {1.0:8.2f}")
    fits = {}
    for mode in ("hard", "smooth"):
        fit = [v for v in VARIANTS if v[0] == mode and v[1] == 40 and v[2] >= 16]
        c = np.array([v[2] for v in fit], float)
        per_step = np.array([ns[v] * v[2] for v in fit])
        b, a0 = np.polyfit(c, per_step, 1)
        fits[mode] = {"fixed_ns_per_chunk_step": a0, "ns_per_sample_step": b}
        print(f"{mode}: fixed {a0 / 1e3:.1f} µs per chunk-step, {b:.0f} ns per sample-step")
    if a.json:
        out = {
            "n_steps": n_steps,
            "rounds": a.rounds,
            "numba_ns_per_step": numba_ns,
            "ns_per_sample_step": {f"{m}_{s}slots_chunk{c}": x for (m, s, c), x in ns.items()},
            "fits": fits,
        }
        a.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
