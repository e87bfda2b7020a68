"""sepjax against its peers on the same model and case, in one process and one run.

    python benchmarks/run.py [--quick] [--json FILE] [--xla-default]

The default separation (2 s, 20 000 RK4 steps of 0.1 ms) with the physics
the peers lack switched off (``benchmarks.peers.PEER_CASE``: no added mass,
no nose lift), so every method integrates the same equations; one extra row
times sepjax on the full default physics. sepjax: compile,
forward rollout (smooth and hard), one gradient of J, batch throughput at
B = 1, 64, 1024, peak memory. Peers on the same equations: scipy solve_ivp
(RK45, rtol 1e-8), a numba fixed-step RK4 loop, diffrax (Tsit5, fixed step
and adaptive). Accuracy of each is its max |q − q_ref| over the saved samples
(1 ms apart) against a converged reference (sepjax RK4 at 0.01 ms), in smooth
mode. On the commands' XLA:CPU path (``sepjax.xla_cpu``: a single rollout's
loops compiled as one function) unless --xla-default. Needs the `bench`
extra: pip install ".[bench]".
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
# One XLA host device per core, so the batch rows shard over both cores (the
# single-rollout rows run on device 0 as before).
if "--xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "")
        + f" --xla_force_host_platform_device_count={os.cpu_count()}"
    )

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

from benchmarks.peers import PEER_CASE  # noqa: E402
from optimize import design as dz  # noqa: E402
from optimize import objective as ob  # noqa: E402
from sepjax import batch, xla_cpu  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import compiled_rollout, initial_state, rollout, simulate  # noqa: E402
from sepjax.metrics import DEFAULT_TEMPERATURE  # noqa: E402


def timed(fn):
    t = time.perf_counter()
    out = fn()
    jax.block_until_ready(out)
    return time.perf_counter() - t, out


def median_time(fn, repeat):
    return statistics.median(timed(fn)[0] for _ in range(repeat))


# The rows are smooth contact unless they say hard: the package's default became hard
# contact (issue 34), and this table's rows and targets were written for smooth.
SMOOTH = 'sim.contact="smooth"'


def params_for(*overrides, peer=True):
    """The default case's Params in smooth contact, under PEER_CASE (``peer``) and
    ``overrides``."""
    return prepare(Config.load(None, [SMOOTH, *(PEER_CASE if peer else ()), *overrides]))[0]


def q_error(y, ref):
    return float(np.max(np.abs(np.asarray(y)[:, :6] - ref[:, :6])))


def peak_rss_mb():
    """This process's peak resident memory [MB] (VmHWM: not inherited from a parent)."""
    try:
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return float(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


CASES = {
    "forward": "smooth forward rollout",
    "forward_hard": "hard forward rollout",
    "gradient": "J and its gradient (forward mode)",
}


def one_case(name):
    """Run one sepjax case alone (for its peak memory)."""
    p = params_for() if name != "forward_hard" else params_for('sim.contact="hard"')
    if name == "gradient":
        obj = ob.baseline(p, 0.5)
        sm = ob.with_mode(p, "smooth")
        d = dz.Design(*(jnp.asarray(getattr(dz.of_params(sm), k)) for k in dz.NAMES))
        jax.block_until_ready(ob.value_and_grad_jit(d, sm, obj))
    else:
        jax.block_until_ready(simulate(p))
    print(peak_rss_mb())


def rss(name, xla_default=False):
    flags = ["--xla-default"] if xla_default else []
    out = subprocess.run(
        [sys.executable, __file__, "--only", name, *flags],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return float(out.split()[-1])


def kernels_per_vector_field(params):
    """XLA kernels (fusions) in one compiled vector-field evaluation."""
    import re

    from sepjax.dynamics import Switches, vector_field

    sw = Switches(jnp.array(False), jnp.array(True), jnp.array(False))
    txt = jax.jit(lambda y: vector_field(0.0, y, (params, sw))).lower(initial_state(params))
    hlo = txt.compile().as_text()
    return len(re.findall(r"= \S+ fusion\(", hlo[hlo.index("ENTRY") :]))


def step_body_size(compiled_text: str) -> tuple[int, int]:
    """(instructions, kernels) in the innermost while-loop body of a compiled
    program: the RK4 step of a rollout, its metrics update included."""
    import re

    comps, cur = {}, None
    for line in compiled_text.splitlines():
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) \(.*\{$", line)
        if m:
            cur = comps.setdefault(m.group(1), [])
        elif line.startswith("}"):
            cur = None
        elif cur is not None and "=" in line:
            cur.append(line)
    inner = [
        comps[b]
        for b in re.findall(r"body=%?([\w.\-]+)", compiled_text)
        if b in comps and not any(" while(" in x for x in comps[b])
    ]
    body = max(inner, key=len)
    return len(body), sum(" fusion(" in x for x in body)


TRANSCENDENTAL = {
    "exp",
    "exp2",
    "log",
    "log1p",
    "expm1",
    "sin",
    "cos",
    "tan",
    "atan2",
    "sqrt",
    "rsqrt",
    "tanh",
    "logistic",
    "pow",
    "erf",
}


def count_transcendentals(params):
    """Transcendental element operations per vector-field evaluation (stage 2,
    thrust on), counted from its jaxpr: each primitive counts its output size."""
    from jax.extend import core as jex_core

    from sepjax.dynamics import Switches, vector_field

    sw = Switches(jnp.array(False), jnp.array(True), jnp.array(False))
    closed = jax.make_jaxpr(lambda y: vector_field(0.0, y, (params, sw)))(initial_state(params))

    def count(jaxpr):
        n = 0
        for eqn in jaxpr.eqns:
            if eqn.primitive.name in TRANSCENDENTAL:
                n += sum(int(np.prod(v.aval.shape)) for v in eqn.outvars)
            for sub in jex_core.jaxprs_in_params(eqn.params):
                n += count(sub)
        return n

    return count(closed.jaxpr)


def exp_cost_ns():
    """Throughput of scalar exp in a compiled loop [ns per call]."""
    from numba import njit

    @njit(cache=True)
    def loop(n):
        s = 0.0
        x = 0.1
        for i in range(n):
            s += math.exp(x + i * 1e-9)
        return s

    loop(10)
    t = time.perf_counter()
    loop(20_000_000)
    return (time.perf_counter() - t) / 20_000_000 * 1e9


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="one repetition of each case")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--only", help=argparse.SUPPRESS)
    ap.add_argument(
        "--xla-default",
        action="store_true",
        help="XLA's default path instead of the commands' (sepjax.xla_cpu)",
    )
    a = ap.parse_args()
    if not a.xla_default:
        xla_cpu.configure()  # before the first computation (the --only children get the flag)
    if a.only:
        return one_case(a.only)
    rep = 1 if a.quick else 5
    res: dict = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, {platform.system()}",
        "jax": jax.__version__,
        "quick": a.quick,
        "xla_path": "default" if a.xla_default else "commands",
    }
    p = params_for()
    ph = params_for('sim.contact="hard"')
    n_steps = p.sim.n_steps
    print(f"default case: {n_steps} RK4 steps of {float(p.sim.dt)} s")

    # converged reference: sepjax RK4 at dt/10, samples every 1 ms
    ref_p = params_for("sim.dt=1e-5", "sim.save_every=100")
    ref = np.asarray(simulate(ref_p).trajectory.y)
    ts = np.asarray(simulate(ref_p).trajectory.t)

    # sepjax forward
    tau = tuple(jnp.asarray(v) for v in DEFAULT_TEMPERATURE)
    t0 = time.perf_counter()
    compiled_rollout.lower(p, tau).compile()
    res["compile_s"] = time.perf_counter() - t0
    simulate(p), simulate(ph)
    res["forward_s"] = median_time(lambda: simulate(p), rep)
    res["forward_hard_s"] = median_time(lambda: simulate(ph), rep)
    res["forward_error_q"] = q_error(simulate(p).trajectory.y, ref)
    # the same rollout at a coarser step, for a comparison at equal accuracy with the adaptive peers
    pc = params_for("sim.dt=2.5e-4")
    simulate(pc)
    res["forward_dt2.5e-4_s"] = median_time(lambda: simulate(pc), rep)
    # samples every 2.5 ms against the reference's every 1 ms: compare every 5 ms
    res["forward_dt2.5e-4_error_q"] = q_error(simulate(pc).trajectory.y[::2], ref[::5])
    res["kernels_per_vector_field"] = kernels_per_vector_field(p)
    # counted on the select form (both stages at every stage, as batches run it):
    # the branching form keeps its RK4 stages in the cond's branches
    select_form = jax.jit(lambda q, t: rollout(q, temperature=t))
    res["step_body_instructions"], res["step_body_kernels"] = step_body_size(
        select_form.lower(p, tau).compile().as_text()
    )
    print(
        f"sepjax forward: compile {res['compile_s']:.2f} s, smooth {res['forward_s']:.3f} s, "
        f"hard {res['forward_hard_s']:.3f} s, error {res['forward_error_q']:.2e}"
    )
    # the full default physics (added mass, nose lift), which the peers do not have
    pf, pfh = params_for(peer=False), params_for('sim.contact="hard"', peer=False)
    simulate(pf), simulate(pfh)
    res["forward_full_physics_s"] = median_time(lambda: simulate(pf), rep)
    res["forward_full_physics_hard_s"] = median_time(lambda: simulate(pfh), rep)
    print(
        f"sepjax forward, full default physics: smooth {res['forward_full_physics_s']:.3f} s, "
        f"hard {res['forward_full_physics_hard_s']:.3f} s"
    )

    # gradient of J
    obj = ob.baseline(p, 0.5)
    sm = ob.with_mode(p, "smooth")
    d = dz.Design(*(jnp.asarray(getattr(dz.of_params(sm), k)) for k in dz.NAMES))
    t0 = time.perf_counter()
    grad_c = ob.value_and_grad_jit.lower(d, sm, obj).compile()
    res["grad_compile_s"] = time.perf_counter() - t0
    # the same step body under forward mode, 3 tangents, counted on the select form
    # too (the objective branches, and keeps its RK4 stages in the cond's branches)

    def grad_select(d, params, o):  # objective.value_and_grad on the select form
        def f(x):
            dx = dz.Design(*x)
            q = dz.apply(params, dx)
            t = ob.score(rollout(q, temperature=o.temperature).metrics, dx, q, o)
            return t.objective, t

        return jax.jacfwd(f, has_aux=True)(jnp.stack([d.stiffness, d.count, d.spacing]))

    res["step_body_instructions_jvp"], res["step_body_kernels_jvp"] = step_body_size(
        jax.jit(grad_select).lower(d, sm, obj).compile().as_text()
    )
    print(
        f"RK4 step body: {res['step_body_instructions']} instructions, "
        f"{res['step_body_kernels']} kernels; with 3 tangents "
        f"{res['step_body_instructions_jvp']}, {res['step_body_kernels_jvp']}"
    )
    grad_c(d, sm, obj)
    res["gradient_s"] = median_time(lambda: grad_c(d, sm, obj), rep)
    print(f"gradient: compile {res['grad_compile_s']:.2f} s, {res['gradient_s']:.3f} s")

    # numba
    from benchmarks.peers import numba_model as nm

    packed = nm.pack(p)
    y0 = np.asarray(initial_state(p))
    dt = float(p.sim.dt)
    k0, k1 = round(float(p.launch.time) / dt), round(float(p.launch.time + p.launch.duration) / dt)

    def numba_loop(q, key):
        """The numba loop on ``q``: (first call s, median s, its samples); its q error
        against sepjax's run of ``q`` goes to ``res[key]`` and stops the run past 1e-9."""
        packed_q = nm.pack(q)

        def run():
            return nm.rollout(y0, dt, n_steps, k0, k1, 10, *packed_q)

        first, y = timed(run)
        res[key] = differs = q_error(y, np.asarray(simulate(q).trajectory.y))
        if differs > 1e-9:
            raise SystemExit(
                f"the numba loop differs from sepjax by {differs:.2e} ({key}): "
                "it no longer integrates sepjax's equations under PEER_CASE"
            )
        return first, median_time(run, rep), y

    res["numba_compile_s"], res["numba_forward_s"], y_nb = numba_loop(p, "numba_vs_sepjax_q")
    res["numba_error_q"] = q_error(y_nb, ref)
    print(
        f"numba: first call {res['numba_compile_s']:.2f} s, {res['numba_forward_s']:.3f} s, "
        f"error {res['numba_error_q']:.2e}, differs from sepjax by {res['numba_vs_sepjax_q']:.1e}"
    )
    # the same loop in hard contact, against sepjax's hard row
    _, res["numba_forward_hard_s"], _ = numba_loop(ph, "numba_vs_sepjax_hard_q")
    print(
        f"numba, hard contact: {res['numba_forward_hard_s']:.3f} s, differs from sepjax by "
        f"{res['numba_vs_sepjax_hard_q']:.1e}"
    )

    # scipy, with the numba RHS and with the same RHS as plain Python
    from benchmarks.peers import adaptive

    def scipy_run(rhs):
        return adaptive.scipy_solve(p, rhs, packed, ts)

    t, (y_sp, nfev) = timed(lambda: scipy_run(nm.rhs))
    res["scipy_forward_s"] = min(t, median_time(lambda: scipy_run(nm.rhs), max(1, rep // 2)))
    res["scipy_error_q"], res["scipy_nfev"] = q_error(y_sp, ref), nfev
    t, (y_py, _) = timed(lambda: scipy_run(nm.rhs.py_func))
    res["scipy_python_rhs_forward_s"] = t
    res["scipy_python_rhs_error_q"] = q_error(y_py, ref)
    print(
        f"scipy RK45 rtol 1e-8: numba RHS {res['scipy_forward_s']:.2f} s, Python RHS "
        f"{res['scipy_python_rhs_forward_s']:.1f} s ({nfev} evaluations), error {res['scipy_error_q']:.2e}"
    )

    # diffrax
    for key, adapt in (("diffrax_fixed", False), ("diffrax_adaptive", True)):
        run = adaptive.diffrax_solver(p, ts, adaptive=adapt)
        t0 = time.perf_counter()
        compiled = run.lower(p).compile()
        res[f"{key}_compile_s"] = time.perf_counter() - t0
        y_dx = compiled(p)
        res[f"{key}_forward_s"] = median_time(lambda c=compiled: c(p), rep)
        res[f"{key}_error_q"] = q_error(y_dx, ref)
        print(
            f"{key}: compile {res[f'{key}_compile_s']:.2f} s, {res[f'{key}_forward_s']:.3f} s, "
            f"error {res[f'{key}_error_q']:.2e}"
        )
    res["diffrax_forward_s"] = res["diffrax_fixed_forward_s"]

    # transcendental bound
    n_tr = count_transcendentals(p)
    ns = exp_cost_ns()
    res["transcendentals_per_step"] = 4 * n_tr
    res["exp_ns"] = ns
    res["transcendental_bound_s"] = 4 * n_tr * n_steps * ns * 1e-9
    print(
        f"transcendentals: {4 * n_tr} per step (all {int(p.gaskets.max_count)} slots), "
        f"{ns:.2f} ns each → bound {res['transcendental_bound_s']:.3f} s"
    )

    # batches
    for b in (1, 64, 1024):
        stacked = batch.stack(
            [params_for(f"gaskets.stiffness={5e5 * (1 + 0.5 * i / b)}") for i in range(b)]
        )
        chunk = min(b, 128)
        warm = jax.tree_util.tree_map(lambda x, n=chunk: x[:n], stacked)
        batch.evaluate(warm, chunk=chunk)
        t = median_time(
            lambda s=stacked, c=chunk: batch.evaluate(s, chunk=c).status, 1 if b == 1024 else rep
        )
        res[f"batch{b}_rollouts_per_s"] = b / t
        print(f"batch {b}: {b / t:.2f} rollouts/s")
    res["batch_peak_rss_mb"] = peak_rss_mb()

    for name in CASES:
        res[f"{name}_peak_rss_mb"] = rss(name, a.xla_default)

    table(res)
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")


def table(r):
    fwd = r["forward_s"]
    rows = [
        ("sepjax forward, smooth", r["forward_s"], r["forward_error_q"], r["compile_s"]),
        ("sepjax forward, hard", r["forward_hard_s"], None, None),
        ("sepjax smooth, full physics", r["forward_full_physics_s"], None, None),
        ("sepjax hard, full physics", r["forward_full_physics_hard_s"], None, None),
        (
            "sepjax forward, smooth, dt 0.25 ms",
            r["forward_dt2.5e-4_s"],
            r["forward_dt2.5e-4_error_q"],
            None,
        ),
        ("sepjax J + gradient", r["gradient_s"], None, r["grad_compile_s"]),
        ("numba RK4 loop", r["numba_forward_s"], r["numba_error_q"], r["numba_compile_s"]),
        ("numba RK4 loop, hard", r["numba_forward_hard_s"], None, None),
        ("scipy RK45 (numba RHS)", r["scipy_forward_s"], r["scipy_error_q"], None),
        (
            "scipy RK45 (Python RHS)",
            r["scipy_python_rhs_forward_s"],
            r["scipy_python_rhs_error_q"],
            None,
        ),
        (
            "diffrax Tsit5 fixed 0.1 ms",
            r["diffrax_fixed_forward_s"],
            r["diffrax_fixed_error_q"],
            r["diffrax_fixed_compile_s"],
        ),
        (
            "diffrax Tsit5 adaptive",
            r["diffrax_adaptive_forward_s"],
            r["diffrax_adaptive_error_q"],
            r["diffrax_adaptive_compile_s"],
        ),
    ]
    print(
        f"\n{'method':30s} {'time s':>9s} {'× sepjax':>9s} {'max q error':>12s} {'compile s':>10s}"
    )
    for name, t, err, c in rows:
        e = "" if err is None else f"{err:.2e}"
        cc = "" if c is None else f"{c:.2f}"
        print(f"{name:30s} {t:9.3f} {t / fwd:9.2f} {e:>12s} {cc:>10s}")
    for b in (1, 64, 1024):
        print(f"batch {b:5d}: {r[f'batch{b}_rollouts_per_s']:8.2f} rollouts/s")


if __name__ == "__main__":
    main()
