"""XLA:CPU settings that make one rollout fast (README, "Speed").

A rollout's RK4 step compiles to about 250 tiny fused kernels, and XLA:CPU's
thunk runtime dispatches each one separately: that dispatch, not the
arithmetic, was most of a run (benchmarks/RESULTS.md). XLA:CPU has a second
path for small loops: a while loop whose HLO cost analysis counts fewer bytes
accessed than ``xla_cpu_small_while_loop_byte_threshold`` (1 KiB by default)
is compiled into one function and called as one thunk. Raising the threshold
to ``SMALL_LOOP_BYTES`` takes a single rollout's loops, and its forward-mode
JVPs with a few tangents, into that path; a vmapped batch of 16 or more stays
above it, where the per-kernel path vectorises over the batch and is the
faster one (both measured in benchmarks/RESULTS.md). LLVM at optimisation
level 1 compiles the one large function about a quarter faster than level 3,
at the same run time; results change only by rounding (1e-15 of each range).

XLA reads ``XLA_FLAGS`` once, when JAX creates its CPU backend, so
``configure`` must run before the process's first computation. sepjax's
commands call it first thing; importing sepjax does not. Setting
``SEPJAX_XLA_CPU=off`` (or 0) leaves ``XLA_FLAGS`` alone, and so does a user's
own ``xla_backend_extra_options`` or optimisation level there. Where a GPU or
TPU plugin is installed it does nothing: the programs would run there.
"""

from __future__ import annotations

import importlib.util
import os

ENV = "SEPJAX_XLA_CPU"
OFF = ("0", "off", "no", "false")
SMALL_LOOP_BYTES = 1_000_000
FLAGS = (
    f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={SMALL_LOOP_BYTES}",
    "--xla_backend_optimization_level=1",
)


def flags(current: str = "") -> str:
    """``current`` (an XLA_FLAGS string) with FLAGS added where it sets neither."""
    out = current.split()
    for f in FLAGS:
        name = f.split("=", 1)[0]
        if not any(c.split("=", 1)[0] == name for c in out):
            out.append(f)
    return " ".join(out)


ACCELERATOR_PLUGINS = ("jax_cuda12_plugin", "jax_cuda13_plugin", "jax_rocm7_plugin", "libtpu")


def accelerator_installed() -> bool:
    """Whether JAX may pick a GPU or TPU here: a plugin for one is installed and
    $JAX_PLATFORMS does not name the CPU alone."""
    if os.environ.get("JAX_PLATFORMS", "").strip().lower() == "cpu":
        return False
    return any(importlib.util.find_spec(m) is not None for m in ACCELERATOR_PLUGINS)


def configure() -> bool:
    """Add FLAGS to this process's XLA_FLAGS (and its children's) unless
    $SEPJAX_XLA_CPU is off or an accelerator may run the programs (the
    optimisation level would apply to its compiler too). Returns whether they
    were added. Has no effect on a backend JAX has already created."""
    if os.environ.get(ENV, "").strip().lower() in OFF or accelerator_installed():
        return False
    os.environ["XLA_FLAGS"] = flags(os.environ.get("XLA_FLAGS", ""))
    return True


def small_loops_active() -> bool:
    """Whether this process's backend compiles a loop over a 4 kB carry as one
    function (it does not at XLA's default 1 KiB threshold)."""
    import jax
    import jax.numpy as jnp

    def loop(x):
        return jax.lax.fori_loop(0, 3, lambda i, y: jnp.sin(y) * 1.5, x)

    text = jax.jit(loop).lower(jnp.zeros(1000, jnp.float32)).compile().as_text()
    return 'xla_cpu_small_call="true"' in (text or "")
