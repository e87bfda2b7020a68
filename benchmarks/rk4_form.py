"""The RK4 stage loop against the unrolled stages, for plain runs and for derivatives.

Not a test. Each row is one fresh process (no compile cache), so its compile time
is XLA's alone: a plain hard rollout's metrics, J of the uniform objective with its
gradient in forward mode (``optimize.objective.value_and_grad``, 3 tangents), and a
smooth J (soft pitch + 1e-5 soft load) with its reverse-mode gradient with respect to
the 20 per-gasket stiffnesses. Run time is the median of ``--repeat`` calls after a
first one. Both forms are forced with $SEPJAX_RK4 (``sepjax.stepform.rk4_form``):

    python benchmarks/rk4_form.py [--case short|default] [--repeat N] [--xla-default]
                                  [--json FILE]

On the commands' XLA:CPU path (``sepjax.xla_cpu``) unless --xla-default.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"]
PROGRAMS = ("forward", "forward_mode", "reverse_mode")


def measure(program: str, case: str, repeat: int) -> dict:
    """Lower, compile and run one program in this process."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from optimize import design, objective
    from sepjax.case import load
    from sepjax.integrate import rollout

    p, _ = load(None, SHORT if case == "short" else [])
    if program == "forward":
        fn, args = jax.jit(lambda q: rollout(q).metrics), (p,)
    elif program == "forward_mode":
        obj = objective.baseline(p, weight=0.5)
        relaxed = objective.with_mode(p, "smooth")
        fn, args = jax.jit(objective.value_and_grad), (design.of_params(relaxed), relaxed, obj)
    else:
        s = p.replace(sim=p.sim.replace(contact="smooth"))

        def j(k):
            m = rollout(s.replace(gaskets=s.gaskets.replace(stiffness=k))).metrics
            return m.soft_pitch + 1e-5 * m.soft_load

        fn, args = jax.jit(jax.value_and_grad(j)), (jnp.asarray(s.gaskets.stiffness),)
    t = time.perf_counter()
    lowered = fn.lower(*args)
    t_lower = time.perf_counter() - t
    t = time.perf_counter()
    compiled = lowered.compile()
    t_compile = time.perf_counter() - t
    jax.block_until_ready(compiled(*args))
    runs = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        runs.append(time.perf_counter() - t)
    return {"lower_s": t_lower, "compile_s": t_compile, "run_s": statistics.median(runs)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("short", "default"), default="default")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--xla-default", action="store_true", help="XLA's default CPU path")
    ap.add_argument("--json", help="write the rows here")
    ap.add_argument("--one", nargs=2, metavar=("PROGRAM", "FORM"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        if not a.xla_default:
            from sepjax import xla_cpu

            xla_cpu.configure()
        print(json.dumps(measure(a.one[0], a.case, a.repeat)))
        return 0
    rows = []
    for program in PROGRAMS:
        for form in ("unrolled", "loop"):
            cmd = [sys.executable, __file__, "--case", a.case, "--repeat", str(a.repeat)]
            cmd += ["--one", program, form] + (["--xla-default"] if a.xla_default else [])
            env = dict(os.environ, SEPJAX_RK4=form)
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
            row = {"program": program, "form": form} | json.loads(out.stdout.splitlines()[-1])
            rows.append(row)
            print(
                f"{program:13s} {form:8s} lower {row['lower_s']:6.2f} s  compile "
                f"{row['compile_s']:6.2f} s  run {row['run_s']:.4f} s",
                flush=True,
            )
    if a.json:
        meta = {"case": a.case, "xla_default": a.xla_default, "machine": platform.processor()}
        with open(a.json, "w") as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
