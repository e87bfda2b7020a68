"""How a rollout writes its RK4 step (static, part of a program's signature):
``Form`` (branching or selecting stages, RK4 stages unrolled or looped) and the
default choice of the RK4 form, $SEPJAX_RK4 and whether the inputs carry
forward-mode tangents (README, "The RK4 form")."""

from __future__ import annotations

import functools
import os
from typing import NamedTuple

import jax
from jax.core import Tracer

RK4_ENV = "SEPJAX_RK4"
RK4_FORMS = ("auto", "unrolled", "loop")

# The tracer of jax.jvp/jacfwd (forward mode; jax.grad/vjp/linearize trace with
# another, LinearizeTracer): JAX has no public name for it. Without it (another
# JAX) "auto" falls back to the unrolled form.
try:
    from jax._src.interpreters.ad import JVPTracer

    _FORWARD: tuple[type, ...] = (JVPTracer,)
except ImportError:  # pragma: no cover
    _FORWARD = ()


@functools.cache
def rk4_form() -> str:
    """How ``rollout`` writes the four RK4 stages unless told: $SEPJAX_RK4, "auto"
    (the default), "unrolled" or "loop" (read once)."""
    form = os.environ.get(RK4_ENV, "auto").strip().lower() or "auto"
    if form not in RK4_FORMS:
        raise ValueError(f"${RK4_ENV} = {form!r}: must be 'auto', 'unrolled' or 'loop'")
    return form


def forward_differentiated(tree) -> bool:
    """Whether a leaf of ``tree`` carries a forward-mode tangent (jvp, jacfwd, also
    under vmap inside them, or around a reverse-mode derivative as in jax.hessian).
    Only tracers that reach the leaves count: inside a jit, checkpoint or scan
    body that a derivative traces from outside, the leaves are plain."""
    for x in jax.tree_util.tree_leaves(tree):
        while isinstance(x, Tracer):
            if isinstance(x, _FORWARD):
                return True
            # a BatchTracer's own value, an AD tracer's primal (nested derivatives)
            x = getattr(x, "val", None) if hasattr(x, "val") else getattr(x, "primal", None)
    return False


def default_unroll(tree=()) -> bool:
    """Whether ``rollout`` of the inputs ``tree`` writes the RK4 stages out.

    "auto": written out for a plain run and under reverse mode, one loop over them
    under forward mode. On this project's 2-core machine (benchmarks/RESULTS.md,
    "The stage loop for derivatives" and "Reverse mode: a checkpoint per step")
    the loop compiles a forward-mode gradient about 3 x faster and runs it
    1.4-1.7 x slower on the commands' XLA:CPU path, which pays up to about 30-40
    gradients of the default case. Under reverse mode each step is recomputed
    from its stored carry, and the written-out stages ran the default case's
    gradient 2.1 x faster than the loop for about 3 s more compile. A plain run
    is up to 4.7 x slower on the loop. Results agree to rounding (1e-12)."""
    form = rk4_form()
    if form == "auto":
        return not forward_differentiated(tree)
    return form == "unrolled"


class Form(NamedTuple):
    """How a step is written (static): ``branch`` evaluates only its own stage's
    equations (a ``lax.cond``), else both stages selected; ``unroll`` writes the
    four RK4 stages out, else one loop over them (``rk4_step``)."""

    branch: bool = False
    unroll: bool = True
