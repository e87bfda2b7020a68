"""XLA:CPU's per-kernel path against its small-loop path (``sepjax.xla_cpu``).

Not a test. Each setting runs in its own child process (XLA reads XLA_FLAGS
once per process), ``--rounds`` times alternately so that machine noise hits
both alike; medians over the rounds. The default case (2 s, 20 000 RK4
steps): compile and run of the smooth and hard forward rollouts (on device 0),
of J with its 3-tangent gradient (``--evaluate``'s), of a vmapped chunk of 64
(sharded over one XLA host device per core, which importing benchmarks.run sets),
and the numba loop as the yardstick, measured in the same child. It also
counts the kernels of the RK4 step body and checks the two settings' outputs
agree:
    python benchmarks/xla_cpu.py [--rounds N] [--json FILE]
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

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = ("default", "sepjax")


def child(setting: str) -> dict:
    sys.path.insert(0, str(ROOT))
    from sepjax import xla_cpu

    if setting == "sepjax":
        xla_cpu.configure()
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from benchmarks.peers import numba_model as nm
    from benchmarks.run import step_body_size
    from optimize import design as dz
    from optimize import objective as ob
    from sepjax import batch
    from sepjax.case import prepare
    from sepjax.config import Config
    from sepjax.integrate import compiled_rollout, initial_state
    from sepjax.metrics import DEFAULT_TEMPERATURE

    def params_for(*o):
        return prepare(Config.load(None, list(o)))[0]

    def timed(fn):
        t = time.perf_counter()
        out = jax.block_until_ready(fn())
        return time.perf_counter() - t, out

    def best_of(fn, n=3):
        return statistics.median(timed(fn)[0] for _ in range(n))

    r = {
        "setting": setting,
        "small_loops": xla_cpu.small_loops_active(),
        "devices": jax.device_count(),
    }
    tau = tuple(jnp.asarray(v) for v in DEFAULT_TEMPERATURE)
    outs = {}
    for mode in ("smooth", "hard"):
        p = params_for(f'sim.contact="{mode}"')
        r[f"compile_{mode}_s"], c = timed(lambda p=p: compiled_rollout.lower(p, tau).compile())
        res = c(p, tau)
        r[f"forward_{mode}_s"] = best_of(lambda c=c, p=p: c(p, tau))
        outs[mode] = np.asarray(res.trajectory.y)
        if mode == "smooth":
            r["step_body_instructions"], r["step_body_kernels"] = step_body_size(c.as_text())
    obj = ob.baseline(p := params_for(), 0.5)
    sm = ob.with_mode(p, "smooth")
    d = dz.Design(*(jnp.asarray(getattr(dz.of_params(sm), k)) for k in dz.NAMES))
    r["compile_gradient_s"], g = timed(lambda: ob.value_and_grad_jit.lower(d, sm, obj).compile())
    val = g(d, sm, obj)
    r["gradient_s"] = best_of(lambda: g(d, sm, obj))
    outs["gradient"] = np.concatenate(
        [np.ravel(np.asarray(a, float)) for a in jax.tree_util.tree_leaves(val)]
    )
    stacked = batch.stack(
        [params_for(f"gaskets.stiffness={5e5 * (1 + i / 128)}") for i in range(64)]
    )
    r["compile_batch64_s"], _ = timed(lambda: batch.evaluate(stacked, chunk=64).status)
    r["batch64_rollouts_per_s"] = 64 / best_of(lambda: batch.evaluate(stacked, chunk=64).status, 2)

    packed = nm.pack(p)
    y0 = np.asarray(initial_state(p))
    dt = float(p.sim.dt)
    k0 = round(float(p.launch.time) / dt)
    k1 = round(float(p.launch.time + p.launch.duration) / dt)
    nm.rollout(y0, dt, p.sim.n_steps, k0, k1, 10, *packed)
    r["numba_s"] = best_of(lambda: nm.rollout(y0, dt, p.sim.n_steps, k0, k1, 10, *packed))
    np.savez(os.environ["SEPJAX_BENCH_OUT"], **outs)
    return r


ROWS = [
    ("compile, smooth forward", "compile_smooth_s", "s"),
    ("smooth forward rollout", "forward_smooth_s", "s"),
    ("hard forward rollout", "forward_hard_s", "s"),
    ("compile, J + gradient", "compile_gradient_s", "s"),
    ("J + gradient (3 tangents)", "gradient_s", "s"),
    ("compile, batch chunk 64", "compile_batch64_s", "s"),
    ("batch 64, all host devices", "batch64_rollouts_per_s", "rollouts/s"),
    ("numba loop (same child)", "numba_s", "s"),
    ("RK4 step body kernels", "step_body_kernels", ""),
]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--child", choices=SETTINGS, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child)))
        return
    runs = {s: [] for s in SETTINGS}
    tmp = Path(os.environ.get("TMPDIR", "/tmp"))
    for i in range(a.rounds):
        for s in SETTINGS:
            env = dict(
                os.environ,
                SEPJAX_BENCH_OUT=str(tmp / f"xla_cpu_{s}.npz"),
                JAX_ENABLE_COMPILATION_CACHE="false",
            )
            env.pop("XLA_FLAGS", None)
            out = subprocess.run(
                [sys.executable, __file__, "--child", s],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            ).stdout
            runs[s].append(json.loads(out.strip().splitlines()[-1]))
            print(f"round {i + 1} {s}: done", file=sys.stderr)
    import numpy as np

    med = {
        s: {
            k: statistics.median(r[k] for r in runs[s])
            for k in runs[s][0]
            if isinstance(runs[s][0][k], (int, float)) and not isinstance(runs[s][0][k], bool)
        }
        for s in SETTINGS
    }
    for s in SETTINGS:
        med[s]["small_loops"] = runs[s][0]["small_loops"]
    a_, b_ = (np.load(tmp / f"xla_cpu_{s}.npz") for s in SETTINGS)
    agree = {k: float(np.nanmax(np.abs(a_[k] - b_[k])) / np.nanmax(np.abs(a_[k]))) for k in a_}
    print(f"\n{'':28s} {'XLA default':>12s} {'sepjax':>12s} {'ratio':>7s}")
    for label, k, unit in ROWS:
        x, y = med["default"][k], med["sepjax"][k]
        print(f"{label:28s} {x:12.4g} {y:12.4g} {y / x:7.2f}  {unit}")
    for s in SETTINGS:
        m = med[s]
        print(
            f"{s}: smooth forward {m['forward_smooth_s'] / m['numba_s']:.2f} × numba, hard "
            f"{m['forward_hard_s'] / m['numba_s']:.2f} ×, gradient "
            f"{m['gradient_s'] / m['forward_smooth_s']:.2f} × its forward; small loops "
            f"{m['small_loops']}"
        )
    print(
        "max |difference| / max |value| between the settings: "
        + ", ".join(f"{k} {v:.1e}" for k, v in agree.items())
    )
    if a.json:
        a.json.write_text(
            json.dumps(
                {
                    "medians": med,
                    "agreement": agree,
                    "rounds": a.rounds,
                    "date": time.strftime("%Y-%m-%d"),
                },
                indent=2,
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
