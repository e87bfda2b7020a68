"""The cost of one gradient of the graded optimiser's J against its number of variables K.

Not a test. On the default case (n = 20, 20 000 steps, smooth contact), the J of
``optimize.graded`` (w = 0.5) as a function of K variables y mapped onto the 40
per-gasket, per-wall log stiffnesses, z = z_0 + A y with a fixed random A (40, K):
the rollout is the same program at every K, only the tangents differ.

In one process, for each K: J with its gradient in forward mode (``jax.jacfwd``,
K tangents) and in reverse mode (``jax.value_and_grad`` through the checkpointed
rollout), compile time and median over interleaved repeats, each against the
median of J alone (one forward rollout). Reverse mode is measured at the K of
``--reverse-k`` (its cost does not depend on K but for the map):

    python benchmarks/gradient_k.py [--repeat N] [--k 3,10,20,40,80,120]
                                    [--reverse-k 3,120] [--json FILE] [--xla-default]

On the commands' XLA:CPU path (``sepjax.xla_cpu``) unless --xla-default.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from gradient import timed  # noqa: E402  (benchmarks/gradient.py, beside this script)

from optimize import graded  # noqa: E402
from sepjax import geometry, xla_cpu  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import rollout  # noqa: E402
from sepjax.params import with_contact  # noqa: E402


def objective(k: int):
    """J(y) for y (K,): the graded optimiser's smooth J of z_0 + A y, and y's zero."""
    base, _ = prepare(Config.load(None, []))
    n = int(round(float(base.gaskets.count)))
    x0 = np.asarray(geometry.slot_positions(base.gaskets))[:n]
    space = graded.Space(
        n, float(base.tube.length), graded.STIFFNESS, graded.MIN_GAP, ("stiffness",), tuple(x0)
    )
    k0 = np.broadcast_to(np.asarray(base.gaskets.stiffness), (n,))
    z0 = jnp.asarray(space.start(k0, k0, x0))
    a = jnp.asarray(np.random.default_rng(0).normal(size=(space.size, k)) / np.sqrt(k))
    goal = graded.goal_for(base, 0.5, 0.0, 0.01, "smooth")
    smooth = with_contact(base, "smooth")

    def j(y):
        lay = space.layout(z0 + a @ y)
        return goal.value(rollout(graded.apply(smooth, lay), temperature=goal.temperature).metrics)

    return j, jnp.zeros(k)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--k", default="3,10,20,40,80,120")
    ap.add_argument("--reverse-k", default="3,120")
    ap.add_argument("--json", help="write the rows here too")
    ap.add_argument("--xla-default", action="store_true", help="XLA's default path")
    args = ap.parse_args()
    if not args.xla_default:
        xla_cpu.configure()
    ks = [int(v) for v in args.k.split(",")]
    rks = [int(v) for v in args.reverse_k.split(",")]
    cases = []  # (name, K, mode, compiled, y)
    j3, y3 = objective(ks[0])
    for name, k, mode in [("J only", ks[0], "primal")] + [
        (f"{mode}, K = {k}", k, mode)
        for mode, group in (("forward", ks), ("reverse", rks))
        for k in group
    ]:
        j, y = objective(k)
        fn = {"primal": j, "forward": lambda y, j=j: (j(y), jax.jacfwd(j)(y))}.get(
            mode, jax.value_and_grad(j)
        )
        t0 = time.perf_counter()
        compiled = jax.jit(fn).lower(y).compile()
        compile_s = time.perf_counter() - t0
        compiled(y)
        cases.append({"case": name, "K": k, "mode": mode, "compile_s": compile_s, "_fn": compiled})
        print(f"compiled {name} in {compile_s:.1f} s", flush=True)
    times = {c["case"]: [] for c in cases}
    for _ in range(args.repeat):  # interleaved: machine noise hits every case alike
        for c in cases:
            times[c["case"]].append(timed(c["_fn"], jnp.zeros(c["K"])))
    primal = statistics.median(times["J only"])
    rows = []
    print(f"{'case':18s} {'compile s':>9s} {'median s':>9s} {'× J alone':>9s}")
    for c in cases:
        m = statistics.median(times[c["case"]])
        row = {k: v for k, v in c.items() if not k.startswith("_")}
        row |= {"median_s": m, "over_forward": m / primal, "times_s": times[c["case"]]}
        rows.append(row)
        print(f"{c['case']:18s} {c['compile_s']:9.2f} {m:9.3f} {m / primal:9.2f}")
    fwd = [(r["K"], r["over_forward"]) for r in rows if r["mode"] == "forward"]
    rev = statistics.median(r["over_forward"] for r in rows if r["mode"] == "reverse")
    slope, icpt = np.polyfit([k for k, _ in fwd], [v for _, v in fwd], 1)
    cross = (rev - icpt) / slope
    print(
        f"forward mode ≈ {icpt:.2f} + {slope:.3f} K rollouts; reverse {rev:.2f}; "
        f"they cross at K ≈ {cross:.1f}"
    )
    if args.json:
        out = {
            "machine": platform.processor() or platform.machine(),
            "path": "xla-default" if args.xla_default else "commands",
            "repeat": args.repeat,
            "rows": rows,
            "forward_fit": {"intercept": icpt, "slope": slope},
            "reverse_over_forward": rev,
            "crossover_K": cross,
        }
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
