"""XLA:CPU's fusion emitters against its older ones, on both XLA:CPU paths.

    python benchmarks/emitters.py [--rounds N] [--json FILE]

Not a test. Each (path, emitters) setting runs in its own child process (XLA
reads XLA_FLAGS once per process), cache off, the settings interleaved round
by round. A child times, on the default case: ``simulate`` in smooth and hard
contact (first call, trim and compile included; median rerun), the uniform J
with its 3-tangent gradient (``objective.value_and_grad_jit``: compile, run)
the reverse-mode gradient of a J of the 20 per-gasket stiffnesses (compile,
run) and a vmapped batch of 64 smooth rollouts on one device (first call,
median rerun, as rollouts/s). A child whose small-loop path is not as its
setting asks stops the run. benchmarks/RESULTS.md, "The suite on XLA:CPU's
older emitters".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

OLDER = "--xla_cpu_use_fusion_emitters=false"
SETTINGS = {  # name: (commands' path?, extra XLA_FLAGS)
    "default path, fusion emitters": (False, ""),
    "default path, older emitters": (False, OLDER),
    "commands' path, fusion emitters": (True, ""),
    "commands' path, older emitters": (True, OLDER),
}


def child(commands: bool) -> dict:
    from sepjax import xla_cpu

    if commands:
        xla_cpu.configure()
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_enable_compilation_cache", False)
    from gradient import timed  # benchmarks/gradient.py, beside this script

    from optimize import design as dz
    from optimize import objective as ob
    from sepjax.case import prepare
    from sepjax.config import Config
    from sepjax.integrate import rollout, simulate

    def params(*over):
        return prepare(Config.load(None, list(over)))[0]

    def median(fn, n=5):
        return statistics.median(timed(fn) for _ in range(n))

    out: dict = {"small_loops": xla_cpu.small_loops_active()}
    for mode in ("smooth", "hard"):
        p = params(f'sim.contact="{mode}"')
        out[f"simulate_{mode}_first_s"] = timed(lambda p=p: simulate(p).metrics.pitch_sub)
        out[f"simulate_{mode}_s"] = median(lambda p=p: simulate(p).metrics.pitch_sub)
    p = params('sim.contact="hard"')
    obj, smooth = ob.baseline(p, 0.5), ob.with_mode(p, "smooth")
    d = dz.Design(*(jnp.asarray(getattr(dz.of_params(smooth), k)) for k in dz.NAMES))
    t = time.perf_counter()
    fwd = ob.value_and_grad_jit.lower(d, smooth, obj).compile()
    out["forward3_compile_s"] = time.perf_counter() - t
    out["forward3_s"] = median(lambda: fwd(d, smooth, obj))
    ps = params('sim.contact="smooth"')

    def j(log_k):  # (20,) log stiffness of both walls' gaskets → J
        g = ps.gaskets.replace(stiffness=jnp.exp(log_k), stiffness_right=jnp.exp(log_k))
        m = rollout(ps.replace(gaskets=g), temperature=(1e-4, 100.0)).metrics
        return m.soft_pitch / 0.03 + m.soft_load / 2e4

    x = jnp.log(jnp.full(int(ps.gaskets.max_count), float(ps.gaskets.stiffness)))
    t = time.perf_counter()
    rev = jax.jit(jax.value_and_grad(j)).lower(x).compile()
    out["reverse_compile_s"] = time.perf_counter() - t
    out["reverse_s"] = median(lambda: rev(x)[1], 3)
    from sepjax import batch

    stiffness = (f"gaskets.stiffness={5e5 * (1 + i / 128)}" for i in range(64))
    stacked = batch.stack([params(k, 'sim.contact="smooth"') for k in stiffness])
    out["batch64_first_s"] = timed(lambda: batch.evaluate(stacked, chunk=64).status)
    out["batch64_rollouts_per_s"] = 64 / median(lambda: batch.evaluate(stacked, chunk=64).status, 3)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", choices=("default", "commands"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child == "commands")))
        return
    rows: dict = {name: [] for name in SETTINGS}
    for _ in range(a.rounds):
        for name, (commands, extra) in SETTINGS.items():
            env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "SEPJAX_XLA_CPU")}
            if extra:
                env["XLA_FLAGS"] = extra
            argv = [sys.executable, __file__, "--child", "commands" if commands else "default"]
            r = subprocess.run(argv, env=env, capture_output=True, text=True)
            if r.returncode != 0:
                sys.exit(f"{name}: the child failed:\n{r.stderr[-3000:]}")
            row = json.loads(r.stdout.strip().splitlines()[-1])
            if row["small_loops"] != commands:  # the flags took effect, or did not
                sys.exit(f"{name}: small_loops_active() = {row['small_loops']}")
            rows[name].append(row)
            print(name, {k: round(v, 3) for k, v in rows[name][-1].items() if k != "small_loops"})
    if a.json:
        a.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
