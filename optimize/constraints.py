"""The ``[design]`` table of a config: the limits an engineer sets on a design
(MODEL.md §9) and the search box, read once for both optimisers.

A limit is a bound on one summary metric, in that metric's unit
(``metrics.SCALAR_LABELS``). Its normalised violation is

    g = (limit − value)/|limit|   for a lower bound ("min"),
    g = (value − limit)/|limit|   for an upper bound ("max"),

positive where the limit is broken (1 where the run did not produce the
metric). A design is feasible when every g ≤ 0 in hard contact: both
optimisers choose among feasible designs only, and a run that finds none
says so and exits 4.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from sepjax import metrics as mx
from sepjax.keys import check
from sepjax.params import impulse_of

# [design] limit keys: (summary metric, "min" or "max" bound).
CONSTRAINTS = {
    "min_clearance_mm": ("min_clearance_mm", "min"),
    "max_uuv_pitch_deg": ("pitch_uuv_deg", "max"),
    "max_gasket_force_N": ("peak_gasket_force_N", "max"),
    "max_vibration_N": ("vibration_load_N", "max"),
    "min_exit_speed_mps": ("exit_speed_mps", "min"),
}
OTHER_KEYS = ("count", "stiffness", "min_gap_m", "vary", "stiffness_grades", "position_step_mm")
# [design] keys of a shaped launch (MODEL.md §4.4), held by its parametrisation (the
# impulse, the push's length, the knots) or, the thrust cap, as a design-only limit.
LAUNCH_KEYS = ("max_thrust_N", "impulse_Ns", "min_impulse_Ns", "max_push_s", "launch_knots")
VARY = ("stiffness", "positions", "launch")
GRADED_VARY = ("stiffness", "positions")  # what --layout graded varies by default
# A feasible design's g may be this far above 0 (rounding of a value on its limit).
TOLERANCE = 1e-9
# How slack a constraint must be (in g) to count as inactive in result.json.
ACTIVE = 0.01


@dataclasses.dataclass(frozen=True)
class DesignTable:
    """The ``[design]`` table: limits {key: value} (only those set), stiffness bounds
    [N/m] (None: the optimiser's own), the least gap between gaskets [m] (None: the
    optimiser's own), the count (None: free; an int: fixed; (lo, hi): a range) and,
    for graded layouts, what varies."""

    limits: dict
    stiffness: tuple[float, float] | None = None
    min_gap_m: float | None = None
    count: int | tuple[int, int] | None = None
    vary: tuple[str, ...] = GRADED_VARY
    # A graded layout's catalogue: the stiffnesses on sale [N/m], increasing, and the
    # step its free positions are drilled at [m] (None: continuous).
    stiffness_grades: tuple[float, ...] | None = None
    position_step: float | None = None
    # A shaped launch's limits (LAUNCH_KEYS, only those set): [N], [N s], [s], knots.
    launch: dict = dataclasses.field(default_factory=dict)

    @classmethod
    def read(cls, table: dict | None) -> DesignTable:
        """Check the table; one-line ValueErrors naming the key and what it must be."""
        table = dict(table or {})
        for k in table:
            check(
                f"design.{k}",
                k,
                k in CONSTRAINTS or k in OTHER_KEYS or k in LAUNCH_KEYS,
                "one of " + ", ".join([*CONSTRAINTS, *OTHER_KEYS, *LAUNCH_KEYS]),
            )
        limits = {}
        for k in CONSTRAINTS:
            if k in table:
                v = table[k]
                check(f"design.{k}", v, _number(v), "a finite number")
                limits[k] = float(v)
        stiffness = table.get("stiffness")
        if stiffness is not None:
            ok = (
                isinstance(stiffness, list)
                and len(stiffness) == 2
                and all(_number(v) for v in stiffness)
            )
            check(
                "design.stiffness",
                stiffness,
                ok and 0 < stiffness[0] < stiffness[1],
                "[lo, hi] with 0 < lo < hi [N/m]",
            )
            stiffness = (float(stiffness[0]), float(stiffness[1]))
        gap = table.get("min_gap_m")
        if gap is not None:
            check("design.min_gap_m", gap, _number(gap) and gap > 0, "> 0 m")
            gap = float(gap)
        count = table.get("count")
        if count is not None:
            whole = isinstance(count, int) and not isinstance(count, bool) and count >= 2
            pair = (
                isinstance(count, list)
                and len(count) == 2
                and all(isinstance(c, int) and not isinstance(c, bool) for c in count)
                and 2 <= count[0] < count[1]
            )
            check(
                "design.count",
                count,
                whole or pair,
                "an integer >= 2 (fixed) or [lo, hi] with 2 <= lo < hi",
            )
            count = count if whole else (count[0], count[1])
        vary = tuple(table.get("vary", GRADED_VARY))
        check(
            "design.vary",
            list(vary),
            bool(vary) and set(vary) <= set(VARY),
            'a non-empty list of "stiffness", "positions" and "launch"',
        )
        launch = {}
        for k in LAUNCH_KEYS:
            if k in table:
                v = table[k]
                if k == "launch_knots":
                    ok = isinstance(v, int) and not isinstance(v, bool) and 2 <= v <= 64
                    check(f"design.{k}", v, ok, "an integer in [2, 64]")
                else:
                    check(f"design.{k}", v, _number(v) and v > 0, "a number > 0")
                launch[k] = v if k == "launch_knots" else float(v)
        check(
            "design.min_impulse_Ns",
            launch.get("min_impulse_Ns"),
            not ("impulse_Ns" in launch and "min_impulse_Ns" in launch),
            "left out where design.impulse_Ns fixes the impulse",
        )
        grades = table.get("stiffness_grades")
        if grades is not None:
            ok = (
                isinstance(grades, list)
                and bool(grades)
                and all(_number(v) and v > 0 for v in grades)
            )
            check(
                "design.stiffness_grades", grades, ok, "a non-empty list of stiffnesses > 0 [N/m]"
            )
            grades = tuple(sorted({float(v) for v in grades}))
        step = table.get("position_step_mm")
        if step is not None:
            check("design.position_step_mm", step, _number(step) and step > 0, "> 0 mm")
            step = float(step) / 1e3
        return cls(limits, stiffness, gap, count, vary, grades, step, launch)

    def check_launch(self, shaped: bool) -> None:
        """A one-line ValueError for a shaped launch's key in a run without one."""
        for k, v in self.launch.items():
            check(f"design.{k}", v, shaped, "set only with --launch shaped (a shaped launch)")

    @property
    def keys(self) -> tuple[str, ...]:
        """The limits' keys, in CONSTRAINTS' order (static in a program)."""
        return tuple(self.limits)

    @property
    def values(self) -> np.ndarray:
        """The limits' values, (len(keys),) (data in a program)."""
        return np.array(list(self.limits.values()), np.float64)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def violations(m: mx.Metrics, keys, values) -> jnp.ndarray:
    """Normalised violations g (positive: violated), (len(keys),), of the limits
    ``values`` (a sequence or array, data) on the metrics of ``keys``. Traceable."""
    out = []
    for i, k in enumerate(keys):
        name, sense = CONSTRAINTS[k]
        v, limit = mx.SCALAR_OF[name](m), values[i]
        # A metric the run did not produce (no exit: no exit speed) breaks its limit by
        # one unit; the value is replaced first, so no NaN reaches a gradient.
        there = jnp.isfinite(v)
        v = jnp.where(there, v, limit)
        scale = jnp.maximum(jnp.abs(limit), 1e-12)
        g = (limit - v) / scale if sense == "min" else (v - limit) / scale
        out.append(jnp.where(there, g, 1.0))
    return jnp.stack(out) if out else jnp.zeros(0)


def feasible(g, status) -> bool:
    """A hard-contact result meets every limit and separated cleanly."""
    return int(status) == mx.OK and bool(np.all(np.asarray(g) <= TOLERANCE))


def rows(summary: dict, g, limits: dict) -> list[dict]:
    """result.json's constraint rows: key, value (in the metric's unit), limit,
    satisfied, active (within ACTIVE of its limit or past it)."""
    out = []
    for (k, limit), gi in zip(limits.items(), np.asarray(g)):
        out.append(
            {
                "key": k,
                "value": summary[CONSTRAINTS[k][0]],
                "limit": float(limit),
                "satisfied": bool(gi <= TOLERANCE),
                "active": bool(gi > -ACTIVE),
            }
        )
    return out


def launch_rows(times, forces, launch: dict) -> list[dict]:
    """result.json's rows of a shaped launch's limits: the peak thrust against
    max_thrust_N, the impulse against impulse_Ns (held equal) or min_impulse_Ns (at
    least), the push against max_push_s."""
    t, f = np.asarray(times, np.float64), np.asarray(forces, np.float64)
    impulse = float(impulse_of(t, f))
    values = {
        "max_thrust_N": float(np.max(f)),
        "impulse_Ns": impulse,
        "min_impulse_Ns": impulse,
        "max_push_s": float(t[-1]),
    }
    out = []
    for k, v in values.items():
        if k not in launch:
            continue
        limit = launch[k]
        equal = k == "impulse_Ns"
        if equal:
            g = abs(v - limit) / limit
        else:
            g = (limit - v) / limit if k.startswith("min") else (v - limit) / limit
        out.append(
            {
                "key": k,
                "value": v,
                "limit": limit,
                "satisfied": bool(g <= TOLERANCE),
                "active": bool(equal or g > -ACTIVE),
            }
        )
    return out
