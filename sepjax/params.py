"""Model parameters (MODEL.md §2) as validated pytrees, SI units, radians.

Each field is named after its config key (``section.key``). Construction only
converts numbers to float64 and fills the derived defaults; ``Params.validate``
checks a whole set once, where a config becomes Params (``Config.build``; also
the design ``optimize --evaluate`` applies), and raises one-line
``ValueError``s that name the key and the allowed range. Intermediate values
(a half-updated fit, a zero run length in a program's signature) are plain
data. Modes and array sizes are static fields, every other number is a float64
leaf, so one compiled rollout serves all values.

Size (about 900 lines): it is the declarations, seven sections of about 90 keys,
each declared once with its unit, range, meaning, source and symbol, and the
checks that need more than one key beside the fields they check.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Self

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from sepjax._pytree import Tree, pytree_dataclass
from sepjax.derived import DERIVED, derive, get_key
from sepjax.keys import (
    BOOL,
    INT,
    LIST,
    NONNEGATIVE,
    PATH,
    POSITIVE,
    STR,
    TRIM,
    Key,
    Range,
    check,
    key,
    require_x64,
    show,
    validate_fields,
)
from sepjax.stability import RK4_LIMIT, stiffest_contact

if TYPE_CHECKING:
    from sepjax.hydro import CnTable

CONTACT_MODES = ("smooth", "hard")
CALIBRATED = "calibrated (`sepjax calibrate calibration/paper.toml`)"


def _is_concrete(v) -> bool:
    return not any(isinstance(x, Tracer) for x in jax.tree_util.tree_leaves(v))


def _f64(v):
    return np.asarray(v, dtype=np.float64) if _is_concrete(v) else v


class _Leaves(Tree):
    """A section: construction converts every data field to a float64 array;
    ``validate`` checks the declared ranges (``keys.validate_fields``), then the
    class's own ``checks``."""

    SECTION = ""

    def __post_init__(self):
        fields = dataclasses.fields(self)  # pyright: ignore[reportArgumentType] (subclasses are)
        static = {f.name for f in fields if f.metadata.get("static")}
        for name, v in vars(self).items():
            if name in static:
                continue
            if isinstance(v, (int, float, np.ndarray, list, tuple)) and not isinstance(v, bool):
                object.__setattr__(self, name, _f64(v))

    def validate(self) -> Self:
        """``self``, or a one-line ``ValueError`` naming the key and its allowed range."""
        validate_fields(self, self.SECTION)
        self.checks()
        return self

    def checks(self):
        """Checks beyond the declared ranges (none by default)."""


@pytree_dataclass
class Env(_Leaves):
    """Environment: water density ρ [kg/m³] and gravity g [m/s²]."""

    SECTION = "env"
    TITLE = "the water"
    rho: float = key(
        1025.0,
        "kg/m^3",
        range=NONNEGATIVE,
        doc="water density",
        source="assumed (sea water)",
        symbol="ρ",
    )
    g: float = key(9.81, "m/s^2", range=NONNEGATIVE, doc="gravity", source="assumed", symbol="g")


@pytree_dataclass
class UUV(_Leaves):
    """The carrier vehicle. Angles [rad], forces [N], moments [N m].

    ``cl``, ``cd``, ``cm`` are ascending polynomial coefficients in α [rad];
    ``added_mass`` is (X_u̇, Z_ẇ, M_q̇) [kg, kg, kg m²]. The trim
    (sepjax.trim.apply, or "trim" in a config) sets alpha, thrust and
    elevator_moment; a bare ``UUV()`` is untrimmed.
    """

    SECTION = "uuv"
    TITLE = "the carrier vehicle"
    mass: float = key(
        5975.0, "kg", range=POSITIVE, doc="mass", source="paper, Table 2", symbol="m_u"
    )
    inertia: float = key(
        9497.4, "kg m^2", range=POSITIVE, doc="pitch inertia", source="paper, Table 2", symbol="J_u"
    )
    volume: float = key(  # None: derived at construction (sepjax.derived)
        None,
        "m^3",
        range=NONNEGATIVE,
        doc="displaced volume",
        source="assumed",
        derived="the UUV with its sub-vehicle is neutrally buoyant before the launch, "
        "(m_u + m_s)/ρ − V_s (flooded tube) or (m_u + m_s)/ρ (dry tube); 0 when ρ = 0",
        symbol="V_u",
    )
    ref_area: float = key(
        1.131,
        "m^2",
        range=POSITIVE,
        doc="reference area of the coefficients",
        source="assumed (a 1.2 m × 6 m hull)",
        symbol="S_u",
    )
    ref_length: float = key(
        6.0,
        "m",
        range=POSITIVE,
        doc="reference length of the coefficients",
        source="assumed (a 1.2 m × 6 m hull)",
        symbol="l_u",
    )
    speed: float = key(
        1.238255,
        "m/s",
        range=NONNEGATIVE,
        doc="forward speed U0",
        source=CALIBRATED,
        symbol="[0.7, 1.3] m/s",
    )
    pitch: float = key(
        math.radians(10.0),
        "deg",
        degrees=True,
        range=Range(-90, 90, True, True),
        doc="initial pitch η10",
        source="paper, Table 2",
        symbol="η10",
    )
    alpha: float = key(
        0.0,
        "deg",
        kind=TRIM,
        degrees=True,
        doc="angle of attack at t = 0",
        source="trim",
        symbol="α0",
    )
    thrust: float = key(
        0.0,
        "N",
        kind=TRIM,
        doc="engine thrust at t = 0",
        source="trim (Table 2's T0 = 40.42 N)",
        symbol="T",
    )
    elevator_moment: float = key(
        0.0,
        "N m",
        kind=TRIM,
        doc="elevator moment at t = 0",
        source="trim (Table 2's M_δe0 = 4470.44 N m)",
        symbol="M_δe",
    )
    cl: tuple = key(
        (0.0, 1.9),
        kind=LIST,
        doc="lift coefficient: polynomial in α [rad], lowest power first",
        source="assumed",
        symbol="C_L(α)",
    )
    cd: tuple = key(
        (0.04547989, 0.0, 1.5),
        kind=LIST,
        doc="drag coefficient: polynomial in α [rad], lowest power first",
        source="assumed; cd[0] calibrated (held so that the trim needs Table 2's T0)",
        symbol="C_D(α)",
    )
    cm: tuple = key(
        (0.0, 1.2),
        kind=LIST,
        doc="pitch-moment coefficient: polynomial in α [rad], lowest power first",
        source="assumed",
        symbol="C_M(α)",
    )
    cmq: float = key(
        -0.1,
        doc="pitch damping coefficient, M_q = ½ ρ V S l² C_mq q",
        source=CALIBRATED,
        symbol="[−1.0, −0.1]",
    )
    added_mass: tuple = key(
        (360.0, 3500.0, 22900.0),
        kind=LIST,
        length=3,
        range=NONNEGATIVE,
        doc="[X_udot, Z_wdot, M_qdot] [kg, kg, kg m^2], the water carried along by the hull",
        source="X_u̇ assumed (slender-hull estimate); Z_ẇ, M_q̇ " + CALIBRATED,
        symbol="(X_u̇, Z_ẇ, M_q̇)",
    )


@pytree_dataclass
class Sub(_Leaves):
    """The sub-vehicle: a cylinder of radius R_s from −l_s1 (tail) to l_s2 (head) [m].

    ``cn_table`` (a ``hydro.CnTable``) replaces the cross-flow law of the
    sectional normal force by the tabulated c_n(α) (MODEL.md §4.6).
    """

    SECTION = "sub"
    TITLE = "the sub-vehicle, a cylinder"
    mass: float = key(
        1195.0, "kg", range=POSITIVE, doc="mass", source="paper, Table 2", symbol="m_s"
    )
    inertia: float = key(
        2050.0, "kg m^2", range=POSITIVE, doc="pitch inertia", source="paper, Table 2", symbol="J_s"
    )
    radius: float = key(
        0.304642, "m", range=POSITIVE, doc="radius R_s", source=CALIBRATED, symbol="[0.25, 0.33] m"
    )
    tail_length: float = key(
        0.8866,
        "m",
        range=POSITIVE,
        doc="centroid to tail; the tail sits on the tube bottom before launch",
        source="paper (Table 2's x_s0)",
        symbol="l_s1",
    )
    head_length: float = key(
        1.94, "m", range=POSITIVE, doc="centroid to head", source=CALIBRATED, symbol="[1.94, 3.0] m"
    )
    crossflow_cd: float = key(
        1.2,
        range=NONNEGATIVE,
        doc="cross-flow drag coefficient η·C_dc of the exposed length",
        source=CALIBRATED,
        symbol="[0.6, 1.2]",
    )
    axial_cd: float = key(
        0.3,
        range=NONNEGATIVE,
        doc="nose drag coefficient on π R_s²",
        source="assumed",
        symbol="C_dx",
    )
    nose_lift_slope: float = key(
        2.4,
        "1/rad",
        range=NONNEGATIVE,
        doc="C_Nα of the potential-flow nose lift on π R_s²; slender-body theory gives 2",
        source=CALIBRATED,
        symbol="[1.6, 2.4] /rad",
    )
    fin_area: float = key(
        0.0,
        "m^2",
        range=NONNEGATIVE,
        doc="fin planform area at the tail, acting once the tail is out",
        source="assumed (the paper states no fins)",
        symbol="S_f",
    )
    fin_lift_slope: float = key(
        3.0,
        "1/rad",
        range=NONNEGATIVE,
        doc="fin lift slope",
        source="assumed (the paper states no fins)",
        symbol="C_Lα,f",
    )
    cn_table: CnTable | None = key(None, kind=PATH, config=False, doc="a hydro.CnTable, or None")
    added_mass: bool = key(
        True,
        kind=BOOL,
        static=True,
        doc="lateral added mass ρ π R_s² per unit exposed length",
        source="assumed",
    )

    # Config keys that are not fields: how they map is written in config.py.
    EXTRA_KEYS = {
        "normal_coefficient_table": Key(
            PATH,
            doc="CSV of c_n(α) (columns `alpha_deg`, `cn`) replacing the cross-flow "
            "term; relative to the config file",
            source="—",
        ),
    }

    @property
    def normal_coefficient_table(self):
        """The CSV path of ``cn_table`` (absolute), or None."""
        return None if self.cn_table is None else self.cn_table.source

    @property
    def volume(self):
        """Displaced volume π R_s² (l_s1 + l_s2) [m³]."""
        return math.pi * self.radius**2 * (self.tail_length + self.head_length)


@pytree_dataclass
class Tube(_Leaves):
    """The launch tube: bottom centre at (x, y) in the UUV frame B [m]."""

    SECTION = "tube"
    TITLE = "the launch tube, fixed in the UUV"
    x: float = key(
        1.1652655,
        "m",
        doc="bottom centre, forward in the UUV frame",
        source="calibrated (held so that the trim needs Table 2's M_δe0)",
        symbol="held",
    )
    y: float = key(
        -0.5, "m", doc="bottom centre, up in the UUV frame", source="assumed", symbol="y_la"
    )
    radius: float = key(
        0.324642,
        "m",
        range=POSITIVE,
        doc="R_la; must exceed sub.radius",
        source="assumed: sub.radius + 20 mm",
        symbol="R_la",
    )
    length: float = key(  # None: derived at construction (sepjax.derived)
        None,
        "m",
        range=POSITIVE,
        doc="L_la",
        source="assumed",
        derived="tail_length + head_length (nose flush with the exit)",
        symbol="L_la",
    )
    flooded: bool = key(
        True,
        kind=BOOL,
        static=True,
        doc="water in the tube: the sub-vehicle is "
        "buoyant on its whole volume; false gives buoyancy on the exposed length "
        "only (the paper's eq. 45)",
        source="assumed",
    )


PER_GASKET = ("stiffness", "stiffness_right", "positions")  # Key(per_gasket=True) in Gaskets


def exact_slots(count) -> int:
    """The slots a layout of ``count`` gaskets needs (the largest of an array): ⌈n⌉."""
    return max(2, int(np.ceil(np.max(np.asarray(count, np.float64)) - 1e-9)))


def with_contact(params, contact: str):
    """``params`` run in ``contact`` mode ("hard" or "smooth"), all else the same."""
    return params.replace(sim=params.sim.replace(contact=contact))


def with_slots(params, max_count: int):
    """``params`` built for ``max_count`` gasket slots (≥ the count); the padded slots
    weigh 0; ``params`` itself where it has them already. Pad before drawing
    per-slot values (they have N_max entries)."""
    if params.gaskets.max_count == max_count:
        return params
    return params.replace(gaskets=params.gaskets.replace(max_count=int(max_count)))


def common_slots(params_list) -> list:
    """Every ``Params`` of the list built for the largest slot count among them, so
    layouts of different counts share one compiled batch (results change by
    rounding only: padded slots weigh 0)."""
    n = max(p.gaskets.max_count for p in params_list)
    return [with_slots(p, n) for p in params_list]


@pytree_dataclass
class Gaskets(_Leaves):
    """Gasket layout: ``max_count`` slots at x_i = first + (i−1) spacing [m].

    ``count`` is data (a float): integer counts weight slots 1 for i ≤ n and
    0 beyond; with ``relaxed`` the weights are σ((n + ½ − i)/count_width)
    (MODEL.md §8). ``max_count`` defaults to ⌈n⌉, so an integer count builds
    the program for exactly its gaskets; batches over counts pad
    (``common_slots``, ``with_slots``), and a relaxed count needs it given.
    Stiffness k_e [N/m], preload δ0 [m].
    """

    SECTION = "gaskets"
    TITLE = "identical gaskets on both walls at x_i = first + (i − 1)·spacing"
    stiffness: float = key(
        5.0e5,
        "N/m",
        range=POSITIVE,
        per_gasket=True,
        doc="k_e: one number "
        "for every gasket, or a list of one per gasket (bottom first; the "
        "left wall's where `stiffness_right` is given)",
        source="paper, §4.2",
        symbol="k_e",
    )
    stiffness_right: float | None = key(
        None,
        "N/m",
        range=POSITIVE,
        per_gasket=True,
        doc="the right wall's k_e, a number or a list of one "
        "per gasket, where it differs from the left's",
        source="—",
        symbol="k_eR",
    )
    positions: float | None = key(
        None,
        "m",
        range=NONNEGATIVE,
        per_gasket=True,
        doc="a list of "
        "one height above the tube bottom per gasket, increasing; "
        "replaces `first` and `spacing`",
        source="—",
        symbol="x_i",
    )
    count: float = key(
        20.0, kind=INT, range=Range(2.0), doc="n, an integer", source="paper, §4.2", symbol="n"
    )
    first: float = key(
        0.1,
        "m",
        range=NONNEGATIVE,
        doc="height of the first gasket above the tube bottom",
        source="assumed",
        symbol="x_1",
    )
    spacing: float = key(  # None: derived at construction (sepjax.derived)
        None,
        "m",
        range=POSITIVE,
        doc="Δl; every gasket must sit inside the tube",
        source="paper (evenly spread, §4.3)",
        derived="(length − 2·first)/(count − 1)",
        symbol="Δl",
    )
    preload: float = key(
        0.0005,
        "m",
        range=NONNEGATIVE,
        doc="initial compression δ0; natural length = tube.radius − sub.radius + preload",
        source="paper, §4.2",
        symbol="δ0",
    )
    count_width: float = key(
        0.25, range=POSITIVE, config=False, doc="width of the relaxed count's slot weights"
    )
    max_count: int = key(  # None: ⌈count⌉, set at construction
        None,
        kind=INT,
        static=True,
        doc="gasket slots the program is "
        "built for; larger pads a layout, so one compiled program serves "
        "several counts",
        source="—",
        symbol="N_max",
        derived="⌈count⌉, exactly the layout's gaskets (a batch over "
        "counts: the largest; the optimiser: at least 40)",
    )
    relaxed: bool = key(
        False,
        kind=BOOL,
        static=True,
        config=False,
        doc="smooth slot weights for a fractional count",
    )

    def __post_init__(self):
        if self.max_count is None:
            check(
                "gaskets.max_count",
                None,
                not self.relaxed,
                "given with a relaxed count "
                "(its weights reach past ⌈count⌉; the optimiser pads to 40)",
            )
            check(
                "gaskets.count",
                self.count,
                _is_concrete(self.count),
                "a concrete value where gaskets.max_count is derived from it",
            )
            object.__setattr__(self, "max_count", exact_slots(self.count))
        for name in PER_GASKET:
            v = getattr(self, name)
            if not isinstance(v, (list, tuple, np.ndarray)) or np.ndim(v) != 1:
                continue
            a = np.asarray(v, np.float64)
            n = int(round(float(np.max(self.count))))
            if a.size != self.max_count:  # a layout's own list, padded to the slots
                check(
                    f"gaskets.{name}",
                    a,
                    a.size == n,
                    f"a number or a list of gaskets.count = {n} values, one per gasket",
                )
                a = np.concatenate([a, np.full(self.max_count - n, a[-1])])
            object.__setattr__(self, name, a)
        super().__post_init__()

    def checks(self):
        check(
            "gaskets.max_count",
            self.max_count,
            isinstance(self.max_count, int) and self.max_count >= 2,
            "an integer >= 2",
        )
        n = self.count
        check(
            "gaskets.count",
            n,
            bool(np.all(n <= self.max_count)),
            f"<= gaskets.max_count = {self.max_count}",
        )
        if not self.relaxed:
            check("gaskets.count", n, bool(np.all(n == np.round(n))), "an integer")
        if self.positions is not None and np.ndim(self.positions) == 1:
            x = np.asarray(self.positions)[: int(round(float(np.max(n))))]
            for i in np.flatnonzero(np.diff(x) <= 0):
                check(
                    f"gaskets.positions[{i + 1}]",
                    x[i + 1],
                    False,
                    f"> gaskets.positions[{i}] = {x[i]:g} m (heights increase, bottom first)",
                )


LAUNCH_PROFILES = ("constant", "piecewise")


def impulse_of(times, forces):
    """∫ f dt of a push linear between knots (M,) [s, N] → [N s]; numpy or traced."""
    return (0.5 * (forces[1:] + forces[:-1]) * (times[1:] - times[:-1])).sum()


@pytree_dataclass
class Launch(_Leaves):
    """Launch thrust from ``time`` t_0 [s]: ``force`` f [N] for ``duration`` t_h [s]
    (``profile`` "constant"), or linear between knots ``(times, forces)`` [s, N],
    times from t_0 (``profile`` "piecewise"; the push ends at the last knot)."""

    SECTION = "launch"
    TITLE = "the launch thrust"
    profile: str = key(
        "constant",
        kind=STR,
        static=True,
        doc='`"constant"` (`force` for `duration`) or `"piecewise"` (linear between '
        "the knots `times`, `forces`; MODEL.md §4.4)",
        source="paper, Table 2 (constant)",
    )
    times: np.ndarray | None = key(
        None,
        "s",
        kind=LIST,
        range=NONNEGATIVE,
        doc="piecewise knots' times after t_0, increasing from 0; the last ends the push "
        "(it replaces `duration`)",
        source="—",
        symbol="t_j",
    )
    forces: np.ndarray | None = key(
        None,
        "N",
        kind=LIST,
        range=NONNEGATIVE,
        doc="the thrust at each of `times`",
        source="—",
        symbol="f_j",
    )
    force: float = key(
        145600.0,
        "N",
        range=NONNEGATIVE,
        doc="launch thrust f along the sub-vehicle axis at its tail (the constant "
        "profile's; a piecewise one reads `forces`)",
        source="paper, Table 2",
        symbol="f",
    )
    duration: float = key(
        0.06,
        "s",
        range=POSITIVE,
        doc="t_h, the push's length (a piecewise push ends at its last knot)",
        source="paper, Table 2",
        symbol="t_h",
    )
    time: float = key(
        0.5, "s", range=NONNEGATIVE, doc="t_0, end of stage 1", source="assumed", symbol="t_0"
    )

    def __post_init__(self):
        if self.profile == "piecewise" and self.times is not None:
            t = np.asarray(self.times, np.float64)
            if t.ndim == 1 and t.size >= 2 and _is_concrete(t):
                object.__setattr__(self, "duration", np.float64(t[-1]))
        super().__post_init__()

    def checks(self):
        check(
            "launch.profile",
            self.profile,
            self.profile in LAUNCH_PROFILES,
            "'constant' or 'piecewise'",
        )
        given = [n for n in ("times", "forces") if getattr(self, n) is not None]
        if self.profile == "constant":
            for name in given:
                check(
                    f"launch.{name}",
                    getattr(self, name),
                    False,
                    'given only with launch.profile = "piecewise"',
                )
            return
        for name in ("times", "forces"):
            check(
                f"launch.{name}",
                getattr(self, name),
                name in given,
                'a list of knots where launch.profile = "piecewise"',
            )
        t, f = np.asarray(self.times), np.asarray(self.forces)
        check("launch.times", t, t.ndim == 1 and t.size >= 2, "a list of at least two knots")
        check(
            "launch.forces",
            f,
            f.shape == t.shape,
            f"a list of {t.size} values, one per launch.times knot",
        )
        check("launch.times[0]", t[0], t[0] == 0.0, "0 (the first knot is the release, t_0)")
        for i in np.flatnonzero(np.diff(t) <= 0):
            check(
                f"launch.times[{i + 1}]",
                t[i + 1],
                False,
                f"> launch.times[{i}] = {t[i]:g} s (knot times increase)",
            )

    def knots(self) -> tuple[np.ndarray, np.ndarray]:
        """(times, forces) of a piecewise profile."""
        if self.times is None or self.forces is None:
            raise ValueError(f"launch.profile = {self.profile!r} has no knots")
        return self.times, self.forces

    @property
    def push(self):
        """The push's length [s]: the last knot's time, or ``duration``."""
        return self.knots()[0][-1] if self.profile == "piecewise" else self.duration

    @property
    def impulse(self):
        """∫ f dt over the push [N s]."""
        if self.profile == "piecewise":
            return impulse_of(*self.knots())
        return self.force * self.duration

    def thrust_at(self, s):
        """The thrust [N] at ``s`` [s] after t_0 (inside the push)."""
        if self.profile == "piecewise":
            return jnp.interp(s, *self.knots())
        return self.force


@pytree_dataclass
class Sim(_Leaves):
    """Integration settings: fixed RK4 step ``dt`` [s] for ``n_steps`` steps.

    ``n_steps``, ``save_every``, ``contact`` and ``quadrature_nodes`` are
    static: they fix the compiled program's shapes and branches.
    """

    SECTION = "sim"
    TITLE = "integration"
    dt: float = key(1e-4, "s", range=POSITIVE, doc="RK4 step", source="—", symbol="Δt")
    eps_compression: float = key(
        1e-5,
        "m",
        range=POSITIVE,
        doc="smooth-mode width of the compression switch",
        source="—",
        symbol="ε_δ",
    )
    eps_station: float = key(
        5e-3,
        "m",
        range=POSITIVE,
        doc="smooth-mode width of the body-end switches",
        source="—",
        symbol="ε_ξ",
    )
    vibration_tau: float = key(
        5e-3,
        "s",
        range=POSITIVE,
        doc="time constant of the vibration load's high-pass filter (MODEL.md §9)",
        source="—",
        symbol="τ_v",
    )
    n_steps: int = key(
        20000, kind=INT, static=True, config=False, doc="RK4 steps: sim.duration / sim.dt"
    )
    save_every: int = key(
        10,
        kind=INT,
        static=True,
        doc="steps between saved samples; must divide the step count",
        source="—",
    )
    contact: str = key(
        "hard",
        kind=STR,
        static=True,
        doc='`"hard"` (the paper\'s step '
        'switches, the reference) or `"smooth"` (differentiable); the optimiser, '
        "calibrate's refinement and sensitivity take smooth themselves",
        source="—",
    )
    quadrature_nodes: int = key(
        16, kind=INT, static=True, doc="Gauss–Legendre nodes over the exposed length", source="—"
    )

    EXTRA_KEYS = {"duration": Key(unit="s", range=POSITIVE, doc="simulated time", source="—")}
    DEFAULT_DURATION = 2.0

    @property
    def duration(self):
        """Simulated time n_steps · dt [s]."""
        return self.n_steps * self.dt

    def checks(self):
        check(
            "sim.duration",
            self.n_steps,
            isinstance(self.n_steps, int) and self.n_steps >= 1,
            "at least one step of sim.dt",
        )
        check(
            "sim.save_every",
            self.save_every,
            isinstance(self.save_every, int) and self.save_every >= 1,
            "an integer >= 1",
        )
        check(
            "sim.save_every",
            self.save_every,
            self.n_steps % self.save_every == 0,
            f"a divisor of the step count {self.n_steps}",
        )
        check("sim.contact", self.contact, self.contact in CONTACT_MODES, "'smooth' or 'hard'")
        check(
            "sim.quadrature_nodes",
            self.quadrature_nodes,
            isinstance(self.quadrature_nodes, int) and 1 <= self.quadrature_nodes <= 128,
            "an integer in [1, 128]",
        )

    @property
    def smooth(self) -> bool:
        return self.contact == "smooth"


SECTIONS = {c.SECTION: c for c in (Env, UUV, Sub, Tube, Gaskets, Launch, Sim)}


@pytree_dataclass
class Params(Tree):
    """Everything one separation needs. Cross-section checks run here."""

    env: Env = dataclasses.field(default_factory=Env)
    uuv: UUV = dataclasses.field(default_factory=UUV)
    sub: Sub = dataclasses.field(default_factory=Sub)
    tube: Tube = dataclasses.field(default_factory=Tube)
    gaskets: Gaskets = dataclasses.field(default_factory=Gaskets)
    launch: Launch = dataclasses.field(default_factory=Launch)
    sim: Sim = dataclasses.field(default_factory=Sim)

    def __post_init__(self):
        if _is_concrete(self):
            require_x64()
            missing = [k for k in DERIVED if get_key(self, k) is None]
            for section, value in derive(self, missing, concrete=True).items():
                object.__setattr__(self, section, value)

    def validate(self) -> Params:
        """``self``, or a one-line ``ValueError``: every section's declared ranges and
        checks (derived values included), then the checks across sections."""
        s, t, g = self.sub, self.tube, self.gaskets
        # first, so a first gasket past the exit is named rather than the negative
        # spacing derived from it
        check(
            "gaskets.first",
            g.first,
            bool(np.all(g.first < t.length)),
            f"< tube.length = {show(t.length)} m (the first gasket sits inside the tube)",
        )
        for f in dataclasses.fields(self):
            getattr(self, f.name).validate()
        if not bool(np.all(s.radius < t.radius)):  # either key may be the one set
            raise ValueError(
                f"sub.radius = {show(s.radius)} m and tube.radius = {show(t.radius)} m: "
                "the sub-vehicle must be narrower than the tube (sub.radius < tube.radius)"
            )
        check(
            "tube.length",
            t.length,
            bool(np.all(t.length > s.tail_length)),
            f"> sub.tail_length = {show(s.tail_length)} m (the locked sub-vehicle sits inside)",
        )
        gap = t.radius - s.radius
        check(
            "gaskets.preload",
            g.preload,
            bool(np.all(g.preload < t.radius)),
            f"< tube.radius = {show(t.radius)} m so the gasket keeps a length "
            f"(natural length = tube.radius - sub.radius + preload, clearance {show(gap)} m)",
        )
        if g.positions is not None:
            n = int(np.ceil(np.max(g.count) - 1e-9))
            top = np.asarray(g.positions)[n - 1]
            check(
                f"gaskets.positions[{n - 1}]",
                top,
                bool(top <= t.length + 1e-12),
                f"<= tube.length = {show(t.length)} m (every gasket sits inside the tube)",
            )
        # The n-th gasket (MODEL.md §8); a relaxed count puts it at x_1 + (n − 1) Δl.
        n_last = g.count if g.relaxed else np.ceil(g.count)
        last = g.first + (n_last - 1) * g.spacing
        check(
            "gaskets.spacing",
            g.spacing,
            bool(np.all(last <= t.length + 1e-12)),
            "small enough that every gasket sits inside the tube: gaskets.first + "
            f"(count - 1) * spacing = {show(last)} m must be <= tube.length = {show(t.length)} m",
        )
        check(
            "launch.time",
            self.launch.time,
            bool(np.all(self.launch.time < self.sim.duration)),
            f"< sim.duration = {self.sim.duration:g} s",
        )
        if self.launch.profile == "piecewise":
            last = len(self.launch.knots()[0]) - 1
            check(
                f"launch.times[{last}]",
                self.launch.duration,
                bool(np.all(self.launch.time + self.launch.duration <= self.sim.duration + 1e-12)),
                f"<= sim.duration - launch.time = {self.sim.duration - self.launch.time:g} s "
                "(the push ends inside the run)",
            )
        omega, n = stiffest_contact(self)
        bound = RK4_LIMIT / omega if omega > 0 else np.inf
        check(
            "sim.dt",
            self.sim.dt,
            bool(np.all(self.sim.dt <= bound)),
            f"<= {bound:.3g} s for RK4 to stay stable on the stiffest gasket contact of this "
            f"layout ({omega:.4g} rad/s with all {n} gaskets engaged on both walls; "
            f"RK4 needs ω·dt <= {RK4_LIMIT:.3f})",
        )
        return self

    @property
    def natural_length(self):
        """Gasket natural length l_e = R_la − R_s + δ0 [m]."""
        return self.tube.radius - self.sub.radius + self.gaskets.preload
