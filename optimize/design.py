"""Gasket design variables and their bounds (MODEL.md §8).

A design is (k_e [N/m], n, Δl [m]) with x_1 fixed. The optimiser holds the
count n at an integer and works on an unconstrained vector z ∈ R² mapped
smoothly into the bounds:

    k_e = exp(log k_min + (log k_max − log k_min) σ(z₀))   (log scale)
    Δl  = Δl_min + (Δl_max(n) − Δl_min) σ(z₁),   Δl_max(n) = (L_la − x_1)/(n − 1)

so every design the optimiser visits satisfies the bounds, and the n-th
gasket never passes the tube exit. σ(z₁) is "Δl as a fraction of its range"
for the given n, which is also how the screen and the reference grids are laid out.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from sepjax._pytree import Tree, pytree_dataclass
from sepjax.keys import check
from sepjax.params import with_slots

NAMES = ("stiffness", "count", "spacing")

# The gasket slots of the optimiser's programs: a design's count varies up to the
# count bound, so every count needs its slot (the config's gaskets.max_count where
# larger). A config's exact count alone would build only its own slots.
SLOTS = 40


def slots(params) -> int:
    """The optimiser's slot count for ``params``: max(gaskets.max_count, SLOTS)."""
    return max(int(params.gaskets.max_count), SLOTS)


def padded(params):
    """``params`` built for ``slots(params)`` gasket slots (the padded ones weigh 0)."""
    return with_slots(params, slots(params))


@pytree_dataclass
class Design(Tree):
    """One gasket scheme: stiffness k_e [N/m], count n (may be relaxed), spacing Δl [m]."""

    stiffness: float
    count: float
    spacing: float

    def as_dict(self) -> dict:
        return {k: float(np.asarray(getattr(self, k))) for k in NAMES}


@pytree_dataclass
class Bounds(Tree):
    """Box of the design search; ``spacing_max`` depends on the count.

    ``first`` (x_1) and ``tube_length`` (L_la) come from the params the
    design applies to (``for_params``), so they are never stale copies.
    """

    first: float  # x_1 [m]
    tube_length: float  # L_la [m]
    stiffness_min: float = 5e4
    stiffness_max: float = 5e6
    count_min: float = 2.0
    count_max: float = float(SLOTS)
    spacing_min: float = 0.05

    def __post_init__(self):
        if isinstance(self.stiffness_min, jax.core.Tracer):
            return
        check(
            "stiffness bounds",
            (self.stiffness_min, self.stiffness_max),
            0 < self.stiffness_min < self.stiffness_max,
            "0 < min < max [N/m]",
        )
        check(
            "count bounds",
            (self.count_min, self.count_max),
            2 <= self.count_min <= self.count_max,
            "2 <= min <= max",
        )
        check(
            "spacing_min",
            self.spacing_min,
            0 < self.spacing_min <= self.spacing_max(self.count_max),
            f"in (0, {self.spacing_max(self.count_max):.4g}] m, the spacing that puts "
            f"gasket {self.count_max:g} at the tube exit",
        )

    @classmethod
    def for_params(cls, params, **kw) -> Bounds:
        """Default bounds of the issue for this tube: n ≤ the optimiser's slots
        (``slots``) and Δl_min = 0.05 m."""
        g, length = params.gaskets, float(params.tube.length)
        spacing_min = kw.pop("spacing_min", 0.05)
        # The largest count whose minimum spacing still fits in the tube.
        fit = 1 + np.floor((length - float(g.first)) / spacing_min + 1e-9)
        count_max = kw.pop("count_max", float(min(slots(params), fit)))
        return cls(
            first=float(g.first),
            tube_length=length,
            count_max=count_max,
            spacing_min=spacing_min,
            **kw,
        )

    def spacing_max(self, count):
        """Δl that puts the n-th gasket at the tube exit [m]."""
        return (self.tube_length - self.first) / (count - 1)


def _logit(p):
    return jnp.log(p) - jnp.log1p(-p)


def from_unconstrained(z, count, b: Bounds) -> Design:
    """z, shape (2,), and the count n → Design inside the bounds."""
    s = jax.nn.sigmoid(z)
    lo, hi = jnp.log(b.stiffness_min), jnp.log(b.stiffness_max)
    k = jnp.exp(lo + (hi - lo) * s[0])
    dl = b.spacing_min + (b.spacing_max(count) - b.spacing_min) * s[1]
    return Design(k, count, dl)


def to_unconstrained(d: Design, b: Bounds, inside: float = 1e-9):
    """Inverse of ``from_unconstrained`` (z, shape (2,)); a design on or past a
    bound maps to the fraction ``inside`` of its range within it."""
    lo, hi = jnp.log(b.stiffness_min), jnp.log(b.stiffness_max)
    s0 = (jnp.log(d.stiffness) - lo) / (hi - lo)
    s1 = (d.spacing - b.spacing_min) / (b.spacing_max(d.count) - b.spacing_min)
    return _logit(jnp.clip(jnp.stack([s0, s1]), inside, 1 - inside))


def of_params(params) -> Design:
    g = params.gaskets
    return Design(g.stiffness, g.count, g.spacing)


def apply(params, d: Design):
    """``params`` with the gasket design replaced (traceable: no validation on tracers)."""
    g = params.gaskets.replace(stiffness=d.stiffness, count=d.count, spacing=d.spacing)
    return params.replace(gaskets=g)


def check_inside(d: Design, b: Bounds) -> None:
    """One-line ValueError when a concrete design leaves the bounds."""
    k, n, dl = (float(np.asarray(v)) for v in (d.stiffness, d.count, d.spacing))
    check(
        "stiffness",
        k,
        b.stiffness_min <= k <= b.stiffness_max,
        f"in [{b.stiffness_min:g}, {b.stiffness_max:g}] N/m",
    )
    check("count", n, b.count_min <= n <= b.count_max, f"in [{b.count_min:g}, {b.count_max:g}]")
    top = b.spacing_max(n)
    check(
        "spacing",
        dl,
        b.spacing_min <= dl <= top + 1e-12,
        f"in [{b.spacing_min:g}, {top:.6g}] m for count {n:g} (the n-th gasket at the tube exit)",
    )
