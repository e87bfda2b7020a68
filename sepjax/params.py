"""Model parameters (MODEL.md §2) as validated pytrees, SI units, radians.

Each field is named after its config key (``section.key``); validation runs
at construction, outside jit, and raises one-line ``ValueError``s that name
the key and the allowed range. Modes and array sizes are static fields, every
other number is a float64 leaf, so one compiled rollout serves all values.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from sepjax._pytree import pytree_dataclass, static

CONTACT_MODES = ("smooth", "hard")


def _is_concrete(v) -> bool:
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(v))


def _f64(v):
    return np.asarray(v, dtype=np.float64) if _is_concrete(v) else v


def check(key: str, value, ok: bool, allowed: str) -> None:
    """Raise ``ValueError('key = value: must be allowed')`` unless ``ok``."""
    if not ok:
        raise ValueError(f"{key} = {_show(value)}: must be {allowed}")


def _show(value) -> str:
    a = np.asarray(value)
    if a.ndim == 0:
        return repr(a.item())
    return repr(a.tolist())


def _finite(key, v):
    if v is None:  # a derived default, resolved by Params
        return
    check(key, v, bool(np.all(np.isfinite(v))), "a finite number")


def _positive(obj, section, *names, unit=""):
    for n in names:
        v = getattr(obj, n)
        _finite(f"{section}.{n}", v)
        check(f"{section}.{n}", v, v is None or bool(np.all(v > 0)), f"> 0{unit}")


def _nonnegative(obj, section, *names, unit=""):
    for n in names:
        v = getattr(obj, n)
        _finite(f"{section}.{n}", v)
        check(f"{section}.{n}", v, v is None or bool(np.all(v >= 0)), f">= 0{unit}")


def _finite_fields(obj, section, *names):
    for n in names:
        _finite(f"{section}.{n}", getattr(obj, n))


class _Leaves:
    """Converts every data field to a float64 array and validates concrete values."""

    def __post_init__(self):
        for name, v in vars(self).items():
            if name in getattr(self, "_static_names", ()):
                continue
            if isinstance(v, (int, float, np.ndarray, list, tuple)) and not isinstance(v, bool):
                object.__setattr__(self, name, _f64(v))
        if _is_concrete([getattr(self, n) for n in vars(self)]):
            self.validate()

    def validate(self):  # pragma: no cover - overridden
        pass


@pytree_dataclass
class Env(_Leaves):
    """Environment: water density ρ [kg/m³] and gravity g [m/s²]."""

    rho: float = 1025.0
    g: float = 9.81

    def validate(self):
        _nonnegative(self, "env", "rho", unit=" kg/m^3")
        _nonnegative(self, "env", "g", unit=" m/s^2")


@pytree_dataclass
class UUV(_Leaves):
    """The carrier vehicle. Angles [rad], forces [N], moments [N m].

    ``cl``, ``cd``, ``cm`` are ascending polynomial coefficients in α [rad];
    ``added_mass`` is (X_u̇, Z_ẇ, M_q̇) [kg, kg, kg m²].
    """

    mass: float = 5975.0
    inertia: float = 9497.4
    volume: float | None = None  # derived: neutral composite (MODEL.md §2)
    ref_area: float = 1.131
    ref_length: float = 6.0
    speed: float = 1.238255
    pitch: float = math.radians(10.0)
    alpha: float = 0.0
    thrust: float = 40.42
    elevator_moment: float = 4470.44
    cl: tuple = (0.0, 1.9)
    cd: tuple = (0.04547989, 0.0, 1.5)
    cm: tuple = (0.0, 1.2)
    cmq: float = -0.1
    added_mass: tuple = (360.0, 3500.0, 22900.0)

    def validate(self):
        _positive(self, "uuv", "mass", unit=" kg")
        _positive(self, "uuv", "inertia", unit=" kg m^2")
        _positive(self, "uuv", "ref_area", unit=" m^2")
        _positive(self, "uuv", "ref_length", unit=" m")
        _nonnegative(self, "uuv", "volume", unit=" m^3")
        _nonnegative(self, "uuv", "speed", unit=" m/s")
        _finite_fields(self, "uuv", "alpha", "thrust", "elevator_moment", "cmq")
        check(
            "uuv.pitch",
            np.degrees(self.pitch),
            bool(np.all(np.abs(self.pitch) < np.pi / 2)),
            "in (-90, 90) deg",
        )
        for n in ("cl", "cd", "cm"):
            v = getattr(self, n)
            check(f"uuv.{n}", v, v.ndim >= 1 and v.shape[-1] >= 1, "a non-empty list of numbers")
            _finite(f"uuv.{n}", v)
        am = self.added_mass
        check("uuv.added_mass", am, am.shape[-1:] == (3,), "three numbers [X_udot, Z_wdot, M_qdot]")
        _finite("uuv.added_mass", am)
        check("uuv.added_mass", am, bool(np.all(am >= 0)),
              "three numbers >= 0 (the mass and inertia of the water carried along)")  # fmt: skip


@pytree_dataclass
class Sub(_Leaves):
    """The sub-vehicle: a cylinder of radius R_s from −l_s1 (tail) to l_s2 (head) [m].

    ``cn_table`` (a ``hydro.CnTable``) replaces the cross-flow law of the
    sectional normal force by the tabulated c_n(α) (MODEL.md §4.6).
    """

    mass: float = 1195.0
    inertia: float = 2050.0
    radius: float = 0.304642
    tail_length: float = 0.8866
    head_length: float = 1.94
    crossflow_cd: float = 1.2
    axial_cd: float = 0.3
    nose_lift_slope: float = 2.4
    fin_area: float = 0.0
    fin_lift_slope: float = 3.0
    cn_table: object = None  # hydro.CnTable replacing the cross-flow law, or None
    added_mass: bool = static(True)

    _static_names = ("added_mass",)

    @property
    def volume(self):
        """Displaced volume π R_s² (l_s1 + l_s2) [m³]."""
        return math.pi * self.radius**2 * (self.tail_length + self.head_length)

    def validate(self):
        _positive(self, "sub", "mass", unit=" kg")
        _positive(self, "sub", "inertia", unit=" kg m^2")
        _positive(self, "sub", "radius", "tail_length", "head_length", unit=" m")
        _nonnegative(self, "sub", "crossflow_cd", "axial_cd", "nose_lift_slope", "fin_lift_slope")
        _nonnegative(self, "sub", "fin_area", unit=" m^2")


@pytree_dataclass
class Tube(_Leaves):
    """The launch tube: bottom centre at (x, y) in the UUV frame B [m]."""

    x: float = 1.1652655
    y: float = -0.5
    radius: float = 0.324642
    length: float | None = None  # derived: l_s1 + l_s2
    flooded: bool = static(True)

    _static_names = ("flooded",)

    def validate(self):
        _finite_fields(self, "tube", "x", "y")
        _positive(self, "tube", "radius", "length", unit=" m")


@pytree_dataclass
class Gaskets(_Leaves):
    """Gasket layout: ``max_count`` slots at x_i = first + (i−1) spacing [m].

    ``count`` is data (a float): integer counts weight slots 1 for i ≤ n and
    0 beyond; with ``relaxed`` the weights are σ((n + ½ − i)/count_width)
    (MODEL.md §8). Stiffness k_e [N/m], preload δ0 [m].
    """

    stiffness: float = 5.0e5
    count: float = 20.0
    first: float = 0.1
    spacing: float | None = None  # derived: (L_la − 2 x_1)/(n − 1)
    preload: float = 0.0005
    count_width: float = 0.25
    max_count: int = static(40)
    relaxed: bool = static(False)

    _static_names = ("max_count", "relaxed")

    def validate(self):
        _positive(self, "gaskets", "stiffness", unit=" N/m")
        _positive(self, "gaskets", "spacing", unit=" m")
        _positive(self, "gaskets", "count_width")
        _nonnegative(self, "gaskets", "first", "preload", unit=" m")
        check(
            "gaskets.max_count",
            self.max_count,
            isinstance(self.max_count, int) and self.max_count >= 2,
            "an integer >= 2",
        )
        n = self.count
        _finite("gaskets.count", n)
        check("gaskets.count", n, bool(np.all(n >= 2)), ">= 2")
        check(
            "gaskets.count",
            n,
            bool(np.all(n <= self.max_count)),
            f"<= gaskets.max_count = {self.max_count}",
        )
        if not self.relaxed:
            check("gaskets.count", n, bool(np.all(n == np.round(n))), "an integer")


@pytree_dataclass
class Launch(_Leaves):
    """Launch thrust f [N] acting for ``duration`` t_h [s] from ``time`` t_0 [s]."""

    force: float = 145600.0
    duration: float = 0.06
    time: float = 0.5

    def validate(self):
        _nonnegative(self, "launch", "force", unit=" N")
        _positive(self, "launch", "duration", unit=" s")
        _nonnegative(self, "launch", "time", unit=" s")


@pytree_dataclass
class Sim(_Leaves):
    """Integration settings: fixed RK4 step ``dt`` [s] for ``n_steps`` steps.

    ``n_steps``, ``save_every``, ``contact`` and ``quadrature_nodes`` are
    static: they fix the compiled program's shapes and branches.
    """

    dt: float = 1e-4
    eps_compression: float = 1e-5
    eps_station: float = 5e-3
    n_steps: int = static(20000)
    save_every: int = static(10)
    contact: str = static("smooth")
    quadrature_nodes: int = static(16)

    _static_names = ("n_steps", "save_every", "contact", "quadrature_nodes")

    @property
    def duration(self):
        """Simulated time n_steps · dt [s]."""
        return self.n_steps * self.dt

    def validate(self):
        _positive(self, "sim", "dt", unit=" s")
        _positive(self, "sim", "eps_compression", "eps_station", unit=" m")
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


# RK4 is stable on the imaginary axis for |λ dt| ≤ 2√2 (an undamped oscillator).
RK4_LIMIT = 2.0 * np.sqrt(2.0)
# Smooth mode's s_y = σ(δ/ε) raises d(k δ s_y)/dδ to k·max(σ(u) + u σ'(u)) ≈ 1.0998 k.
_u = np.linspace(-20.0, 20.0, 200001)
_sig = 1.0 / (1.0 + np.exp(-_u))
SMOOTH_STIFFENING = float(np.max(_sig * (1.0 + _u * (1.0 - _sig))))


def stiffest_contact(params) -> tuple[float, int]:
    """Highest natural frequency [rad/s] of the sub-vehicle on its gaskets, and the count.

    Every gasket of the layout on both walls in contact (as at the start of
    stage 2, when all are preloaded), lateral and pitch modes coupled, each body
    pair on its reduced mass and inertia; the sub-vehicle is scanned through
    the tube so the lever arms of the stiffest position count.
    """
    g, s, u, t = params.gaskets, params.sub, params.uuv, params.tube
    n = int(np.ceil(np.max(g.count) - 1e-9))
    k = float(np.max(g.stiffness)) * (SMOOTH_STIFFENING if params.sim.smooth else 1.0)
    x = float(np.min(g.first)) + np.arange(n) * float(np.min(g.spacing))
    m_s, m_u = float(np.min(s.mass)), float(np.min(u.mass))
    j_s, j_u = float(np.min(s.inertia)), float(np.min(u.inertia))
    mu, j = m_s * m_u / (m_s + m_u), j_s * j_u / (j_s + j_u)
    l1, l2 = float(s.tail_length), float(s.head_length)
    omega = 0.0
    for x_s in np.linspace(l1, float(t.length) + l1, 65):
        d = x - x_s
        d = d[(d >= -l1) & (d <= l2)]
        stiff = 2.0 * k * np.array([[d.size, d.sum()], [d.sum(), (d * d).sum()]])
        scale = np.diag([mu**-0.5, j**-0.5])
        omega = max(omega, float(np.sqrt(max(np.linalg.eigvalsh(scale @ stiff @ scale)))))
    return omega, n


DERIVED = ("tube.length", "gaskets.spacing", "uuv.volume")  # in dependency order


def _get(params, key):
    section, name = key.split(".")
    return getattr(getattr(params, section), name)


def derive(params, keys, *, concrete: bool = False) -> dict:
    """The sections of ``params`` with the derived defaults in ``keys`` recomputed.

    Traceable; returns ``{section: dataclass}`` for ``params.replace(**...)``.

    * tube.length = l_s1 + l_s2 (the nose flush with the exit);
    * gaskets.spacing = (L_la − 2 x_1)/(⌈n⌉ − 1) (evenly spread);
    * uuv.volume: the composite neutrally buoyant before launch,
      (m_u + m_s)/ρ − V_s with a flooded tube, (m_u + m_s)/ρ with a dry one, 0 when ρ = 0.
    """
    xp = np if concrete else jnp
    f = (lambda v: np.asarray(v, np.float64)) if concrete else (lambda v: v)
    s, t, g, u, rho = params.sub, params.tube, params.gaskets, params.uuv, params.env.rho
    out = {}
    if "tube.length" in keys:
        t = out["tube"] = t.replace(length=f(s.tail_length + s.head_length))
    if "gaskets.spacing" in keys:
        spacing = (t.length - 2 * g.first) / (xp.ceil(g.count) - 1)
        out["gaskets"] = g.replace(spacing=f(spacing))
    if "uuv.volume" in keys:
        safe = xp.where(rho == 0, 1.0, rho)
        wet = s.volume if t.flooded else 0.0
        out["uuv"] = u.replace(volume=f(xp.where(rho == 0, 0.0, (u.mass + s.mass) / safe - wet)))
    return out


@pytree_dataclass
class Params:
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
            self._derive()
            self.validate()

    def _derive(self):
        """Fill the derived defaults (None) from the other values (MODEL.md §2)."""
        missing = [k for k in DERIVED if _get(self, k) is None]
        if "tube.length" in missing:
            object.__setattr__(self, "tube", derive(self, ["tube.length"], concrete=True)["tube"])
        g = self.gaskets
        check(
            "gaskets.first",
            g.first,
            bool(np.all(g.first < self.tube.length)),
            f"< tube.length = {_show(self.tube.length)} m (the first gasket sits inside the tube)",
        )
        rest = [k for k in missing if k != "tube.length"]
        for section, value in derive(self, rest, concrete=True).items():
            object.__setattr__(self, section, value)

    def validate(self):
        s, t, g = self.sub, self.tube, self.gaskets
        check(
            "sub.radius",
            s.radius,
            bool(np.all(s.radius < t.radius)),
            f"< tube.radius = {_show(t.radius)} m",
        )
        check(
            "tube.length",
            t.length,
            bool(np.all(t.length > s.tail_length)),
            f"> sub.tail_length = {_show(s.tail_length)} m (the locked sub-vehicle sits inside)",
        )
        gap = t.radius - s.radius
        check(
            "gaskets.preload",
            g.preload,
            bool(np.all(g.preload < t.radius)),
            f"< tube.radius = {_show(t.radius)} m so the gasket keeps a length "
            f"(natural length = tube.radius - sub.radius + preload, clearance {_show(gap)} m)",
        )
        # The n-th gasket (MODEL.md §8); a relaxed count puts it at x_1 + (n − 1) Δl.
        n_last = g.count if g.relaxed else np.ceil(g.count)
        last = g.first + (n_last - 1) * g.spacing
        check(
            "gaskets.spacing",
            g.spacing,
            bool(np.all(last <= t.length + 1e-12)),
            "small enough that every gasket sits inside the tube: gaskets.first + "
            f"(count - 1) * spacing = {_show(last)} m must be <= tube.length = {_show(t.length)} m",
        )
        check(
            "launch.time",
            self.launch.time,
            bool(np.all(self.launch.time < self.sim.duration)),
            f"< sim.duration = {self.sim.duration:g} s",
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

    @property
    def natural_length(self):
        """Gasket natural length l_e = R_la − R_s + δ0 [m]."""
        return self.tube.radius - self.sub.radius + self.gaskets.preload
