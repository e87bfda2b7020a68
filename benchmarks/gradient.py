"""Benchmark of one gradient of J on the default case (2 s, 20 000 steps).

Not a test. In one process: the smooth forward rollout, J's gradient in
forward mode (3 tangents as ``--evaluate`` takes it; 2 at a fixed count as the
optimiser does) and in reverse mode through the checkpointed scan, with respect to
the design and to each gasket slot's stiffness; compile times and medians. With --rss each case also runs
alone in a fresh process that reports its peak resident memory (compile and
run; the baseline's J is compiled in each process too):
    python benchmarks/gradient.py [--repeat N] [--rss] [--xla-default] [--json PATH]

On the commands' XLA:CPU path (``sepjax.xla_cpu``) unless --xla-default.
"""

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)

from optimize import design as dz  # noqa: E402
from optimize import objective as ob  # noqa: E402
from sepjax import xla_cpu  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import rollout  # noqa: E402


def timed(fn, *args):
    t = time.perf_counter()
    jax.block_until_ready(fn(*args))
    return time.perf_counter() - t


def peak_rss_mb():
    """Peak resident memory [MB]; VmHWM, which a child does not inherit from its parent."""
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return float(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def rss_of(index):
    out = subprocess.run(
        [sys.executable, __file__, "--only", str(index)], check=True, capture_output=True, text=True
    ).stdout
    return float(out.split()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rss", action="store_true")
    ap.add_argument("--only", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--json", help="write the rows here too")
    ap.add_argument(
        "--xla-default",
        action="store_true",
        help="XLA's default path instead of the commands' (sepjax.xla_cpu)",
    )
    args = ap.parse_args()
    if not args.xla_default:
        xla_cpu.configure()  # before the first computation; --only children inherit it
    base, _ = prepare(Config.load(None, []))
    params = ob.with_mode(base, "smooth")
    obj = ob.baseline(base, 0.5)
    d = dz.of_params(params)
    d = dz.Design(*(jnp.asarray(getattr(d, k)) for k in dz.NAMES))
    exact = ob.with_mode(base, "smooth", relaxed_count=False)
    bounds = dz.Bounds.for_params(base)

    def stiffnesses(d):
        return d.stiffness * jnp.ones(params.gaskets.max_count)

    def per_gasket(k, d):
        p = dz.apply(params, d)
        p = p.replace(gaskets=p.gaskets.replace(stiffness=k))
        return ob.score(rollout(p, temperature=obj.temperature).metrics, d, p, obj).objective

    cases = {
        "forward rollout (trajectory + metrics)": jax.jit(lambda d: rollout(dz.apply(params, d))),
        "J only": jax.jit(lambda d: ob.terms(d, params, obj).objective),
        "J + gradient, forward mode, 3 tangents (--evaluate)": jax.jit(
            lambda d: ob.value_and_grad(d, params, obj)
        ),
        # the optimiser's: ∂J/∂(k_e, Δl) at a fixed integer count, exact slots
        "J + gradient, forward mode, 2 tangents (optimiser)": jax.jit(
            lambda d: ob.value_and_grad_z(
                dz.to_unconstrained(d, bounds), d.count, bounds, exact, obj
            )
        ),
        "J + gradient, reverse mode (jax.grad)": jax.jit(
            jax.value_and_grad(lambda d: ob.terms(d, params, obj).objective)
        ),
        # issue 31's case: ∂J/∂k of every gasket slot (the stiffness as a vector)
        "J + gradient, reverse mode, per gasket": jax.jit(
            lambda d: jax.value_and_grad(per_gasket)(stiffnesses(d), d)
        ),
    }
    if args.only is not None:
        jax.block_until_ready(list(cases.values())[args.only](d))
        print(peak_rss_mb())
        return
    compiled, rows = {}, []
    for i, (name, fn) in enumerate(cases.items()):
        t0 = time.perf_counter()
        compiled[name] = fn.lower(d).compile()
        rows.append([name, time.perf_counter() - t0, [], rss_of(i) if args.rss else float("nan")])
        compiled[name](d)
    for _ in range(args.repeat):  # interleaved, so machine noise hits every case alike
        for row in rows:
            row[2].append(timed(compiled[row[0]], d))
    fwd = statistics.median(rows[0][2])
    print(f"{'case':42s} {'compile s':>9s} {'median s':>9s} {'× forward':>9s} {'peak RSS MB':>11s}")
    out = []
    for name, c, ts, mem in rows:
        m = statistics.median(ts)
        print(f"{name:42s} {c:9.2f} {m:9.3f} {m / fwd:9.2f} {mem:11.0f}")
        out.append({"case": name, "compile_s": c, "median_s": m, "times_s": ts, "peak_rss_mb": mem})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(
                {"xla_default": args.xla_default, "repeat": args.repeat, "rows": out}, f, indent=1
            )


if __name__ == "__main__":
    main()
