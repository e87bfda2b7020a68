"""Separation metrics (MODEL.md §9), accumulated over every RK4 step.

``init``/``update`` run inside the scan; ``Metrics`` is the result pytree
(float64 arrays, NaN where a quantity never occurred); ``summary`` turns one
unbatched ``Metrics`` into the ``summary.json`` dictionary.

Size (about 450 lines): the accumulators run inside the scan and ``summary``
reads every one of them, so both stay beside the ``Metrics`` fields.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp
import numpy as np

from sepjax import geometry as geo
from sepjax import kinematics as kin

if TYPE_CHECKING:
    from sepjax.params import Params

NAN = jnp.nan
SIDES = ("left", "right")

# The outcome of a run, one code each (a batch carries them as an int array).
# Only OK is a separation: a strike (the body reaches the wall or the lip,
# bottoms out, or comes back through the exit plane) and a run that never
# leaves the tube are failed separations; their metrics are still reported.
OK, NONFINITE, STRIKE, NO_EXIT = 0, 1, 2, 3
STATUS = ("ok", "nonfinite", "strike", "no_exit")
STRIKE_TIMES = ("wall_time", "lip_time", "bottom_time", "return_time")
# The scalar keys of ``summary`` (sweep.csv's metric columns): name and unit.
SCALAR_LABELS = {
    "pitch_sub_deg": ("sub-vehicle peak pitch", "deg"),
    "pitch_uuv_deg": ("UUV peak pitch change", "deg"),
    "peak_load_N": ("peak combined wall load (all gaskets on one wall)", "N"),
    "peak_gasket_force_N": ("peak single-gasket force", "N"),
    "load_fluctuation_N": ("right-wall load, total variation", "N"),
    "vibration_load_N": ("vibration load, RMS high-pass wall force (larger wall)", "N"),
    "vibration_load_left_N": ("left-wall vibration load, RMS high-pass", "N"),
    "vibration_load_right_N": ("right-wall vibration load, RMS high-pass", "N"),
    "exit_time_s": ("exit time", "s"),
    "exit_speed_mps": ("exit speed", "m/s"),
    "min_clearance_mm": ("minimum wall clearance", "mm"),
}
SCALARS = tuple(SCALAR_LABELS)
# Each scalar metric from a Metrics in its SCALAR_LABELS unit (traceable).
SCALAR_OF = {
    "pitch_sub_deg": lambda m: jnp.degrees(m.pitch_sub),
    "pitch_uuv_deg": lambda m: jnp.degrees(m.pitch_uuv),
    "peak_load_N": lambda m: m.peak_load,
    "peak_gasket_force_N": lambda m: m.peak_gasket_force,
    "load_fluctuation_N": lambda m: m.load_fluctuation,
    "vibration_load_N": lambda m: jnp.maximum(m.vibration_left, m.vibration_right),
    "vibration_load_left_N": lambda m: m.vibration_left,
    "vibration_load_right_N": lambda m: m.vibration_right,
    "exit_time_s": lambda m: m.exit_time,
    "exit_speed_mps": lambda m: m.exit_speed,
    "min_clearance_mm": lambda m: 1e3 * m.min_clearance,
}


class Metrics(NamedTuple):
    """Per-run metrics; lengths in m, forces in N, angles in rad, times in s."""

    pitch_sub: jnp.ndarray  # max |η2| over stage 2
    pitch_uuv: jnp.ndarray  # max |η1 − η10| over stage 2
    peak_load: jnp.ndarray  # max over stage 2 of max(F_L, F_R)
    peak_gasket_force: jnp.ndarray  # max single-gasket force over stage 2
    load_fluctuation: jnp.ndarray  # total variation of F_R over stage 2
    vibration_left: jnp.ndarray  # RMS over stage 2 of F_L's high-pass part (``vibration``)
    vibration_right: jnp.ndarray
    max_comp_left: jnp.ndarray  # (N_max,) max active compression per slot
    max_comp_right: jnp.ndarray
    min_clearance: jnp.ndarray  # min gap sub-vehicle to wall at gaskets and lip
    exit_time: jnp.ndarray  # tail crosses the exit plane (NaN: never)
    exit_speed: jnp.ndarray  # tail speed along the tube axis then
    wall_time: jnp.ndarray  # first gasket compressed past l_e (NaN: never)
    wall_side: jnp.ndarray  # 0 left, 1 right
    wall_gasket: jnp.ndarray  # slot index, 0-based, of a gasket past l_e then (−1: none)
    wall_x: jnp.ndarray  # tube station of the touch [m]
    lip_time: jnp.ndarray
    lip_side: jnp.ndarray
    bottom_time: jnp.ndarray  # tail reaches the tube bottom before exit
    return_time: jnp.ndarray  # tail back inside the tube after exit
    nonfinite_time: jnp.ndarray  # first step whose state is not finite
    last_finite_time: jnp.ndarray
    last_finite_state: jnp.ndarray  # (12,)
    last_finite_stage: jnp.ndarray
    soft_pitch: jnp.ndarray  # smooth max of |η2| over stage 2 (see ``finish``)
    soft_load: jnp.ndarray  # smooth max of max(F_L, F_R) over stage 2
    stage2_duration: jnp.ndarray  # [s]


# Temperatures of the smooth maxima: (pitch [rad], load [N]).
DEFAULT_TEMPERATURE = (1e-4, 100.0)


def _peak(x):
    """max(x) whose derivative is the largest element's. ``jnp.max``'s JVP finds that
    element by comparing x with the maximum for equality, and XLA may round the two
    copies differently once it fuses them: measured, ∂(peak gasket force) came out
    NaN with 20 gasket slots and right with 40. A gather by index compares nothing."""
    return x[jnp.argmax(x)]


class Acc(NamedTuple):
    m: Metrics
    prev_force_right: jnp.ndarray
    prev_tail: jnp.ndarray
    prev_tail_speed: jnp.ndarray
    lse_pitch: jnp.ndarray  # log Σ Δt exp(|η2|/τ_P) over stage-2 steps
    lse_load: jnp.ndarray
    trend: jnp.ndarray  # (2, 2): the filter's two low-pass stages (rows) per wall (columns) [N]
    vib_sq: jnp.ndarray  # (2,) ∫ (F − trend)² dt over stage 2 per wall [N² s]


def vibration_filter(trend, force, gain):
    """One step of the vibration high-pass (MODEL.md §9): two first-order high-passes
    of time constant τ_v in cascade, H(s) = (τ_v s)²/(1 + τ_v s)². Each removes its
    input's low-pass trend ``x += gain·(input − x)``, gain = 1 − exp(−Δt/τ_v); two
    of them pass neither the load's level nor its slope.

    trend (2, W) [N], force (W,) [N] → (new trend (2, W), high-pass part (W,) [N]).
    """
    x1 = trend[0] + gain * (force - trend[0])
    r = force - x1  # first-order high-pass of F
    x2 = trend[1] + gain * (r - trend[1])
    return jnp.stack([x1, x2]), r - x2


def init(params: Params, y0) -> Acc:
    n = params.gaskets.max_count
    z = jnp.zeros(())
    nan = jnp.full((), NAN)
    m = Metrics(
        pitch_sub=z,
        pitch_uuv=z,
        peak_load=z,
        peak_gasket_force=z,
        load_fluctuation=z,
        max_comp_left=jnp.zeros(n),
        max_comp_right=jnp.zeros(n),
        min_clearance=jnp.full((), jnp.inf),
        exit_time=nan,
        exit_speed=nan,
        wall_time=nan,
        wall_side=z - 1,
        wall_gasket=z - 1,
        wall_x=nan,
        lip_time=nan,
        lip_side=z - 1,
        bottom_time=nan,
        return_time=nan,
        nonfinite_time=nan,
        last_finite_time=z,
        last_finite_state=y0,
        last_finite_stage=z + 1,
        soft_pitch=nan,
        soft_load=nan,
        stage2_duration=z,
        vibration_left=nan,
        vibration_right=nan,
    )
    return Acc(m, nan, nan, nan, z - jnp.inf, z - jnp.inf, jnp.zeros((2, 2)), jnp.zeros(2))


def body_gap(x_s, y_s, eta2, params: Params, *, left: bool):
    """Smallest wall gap of one side of the body inside the tube, and its station [m]."""
    s, length = params.sub, params.tube.length
    c2, t2 = jnp.cos(eta2), jnp.tan(eta2)
    off = -s.radius * t2 if left else s.radius * t2  # surface-line station shift
    ends = x_s + (jnp.stack([-s.tail_length, s.head_length]) + off) * c2
    inside = ends[0] < length
    stations = jnp.clip(ends, 0.0, length)
    dl, dr, _, _ = geo.compressions(x_s, y_s, eta2, stations, params)
    gaps = params.natural_length - (dl if left else dr)
    i = jnp.argmin(gaps)
    return jnp.where(inside, gaps[i], jnp.inf), stations[i]


def _first(old_time, happens, t):
    return jnp.where(jnp.isnan(old_time) & happens, t, old_time)


def stage_label(switches):
    """1 locked, 2 in the tube, 3 after the exit."""
    return jnp.where(switches.locked, 1, jnp.where(switches.latched, 3, 2))


def update(acc: Acc, t, y, switches, latched_before, aux, params: Params, temperature) -> Acc:
    """Fold the state at the start of one RK4 step into the accumulators."""
    m = acc.m
    s, tube, g = params.sub, params.tube, params.gaskets
    q, qd = kin.pose(y), kin.rates(y)
    x_s, y_s, eta2 = q.x_s, q.y_s, q.eta2
    stage2 = ~switches.locked & ~switches.latched
    in_tube = ~switches.latched

    f_l, f_r = jnp.sum(aux.force_left), jnp.sum(aux.force_right)
    load = jnp.maximum(f_l, f_r)
    single = jnp.maximum(_peak(aux.force_left), _peak(aux.force_right))

    def smax(old, new):
        return jnp.where(stage2, jnp.maximum(old, new), old)

    # Geometric (hard) findings, whatever the contact mode. The wall gap along a
    # side of the body is linear in the tube station, so its minimum over the part
    # inside the tube sits at an end of that part: the tail corner or the head
    # corner, or the lip where the body crosses it. The gasket-station gaps
    # only name the gasket that bottoms out.
    l_e = params.natural_length
    real = geo.slot_weights(g) > 0.5
    on_l = real & (aux.xi_left > -s.tail_length) & (aux.xi_left < s.head_length)
    on_r = real & (aux.xi_right > -s.tail_length) & (aux.xi_right < s.head_length)
    gap_l = jnp.where(on_l, l_e - aux.delta_left, jnp.inf)
    gap_r = jnp.where(on_r, l_e - aux.delta_right, jnp.inf)
    body_l, station_l = body_gap(x_s, y_s, eta2, params, left=True)
    body_r, station_r = body_gap(x_s, y_s, eta2, params, left=False)
    clearance = jnp.minimum(body_l, body_r)  # covers the gasket stations too
    lip_dl, lip_dr, lip_xl, lip_xr = geo.compressions(x_s, y_s, eta2, tube.length, params)
    lip_on_l = (lip_xl > -s.tail_length) & (lip_xl < s.head_length)
    lip_on_r = (lip_xr > -s.tail_length) & (lip_xr < s.head_length)
    lip_l = lip_on_l & (l_e - lip_dl < 0)
    lip_r = lip_on_r & (l_e - lip_dr < 0)
    wall_l, wall_r = body_l < 0, body_r < 0
    wall_now = stage2 & (wall_l | wall_r) & jnp.isnan(m.wall_time)
    gasket_gap = jnp.where(wall_l, gap_l, gap_r)
    wall_index = jnp.where(jnp.min(gasket_gap) < 0, jnp.argmin(gasket_gap), -1)
    lip_now = stage2 & (lip_l | lip_r) & jnp.isnan(m.lip_time)

    tail = geo.tail_station(x_s, eta2, params)
    tail_y = y_s - s.tail_length * jnp.sin(eta2)
    tail_speed = qd.xd_s + s.tail_length * jnp.sin(eta2) * qd.w2
    exits = switches.latched & ~latched_before
    # The exit interpolation reads the previous step only on the exit step. Elsewhere
    # its inputs are replaced first (they start NaN, and the tail stands still in
    # stage 1), so no 0 · NaN reaches a reverse-mode gradient through the discarded
    # branch; the exit step's arithmetic is unchanged.
    prev_tail = jnp.where(exits, acc.prev_tail, tail - 1.0)
    prev_tail_speed = jnp.where(exits, acc.prev_tail_speed, tail_speed)
    frac = (tube.length - prev_tail) / (tail - prev_tail)
    back = switches.latched & ~exits & (tail < tube.length) & (jnp.abs(tail_y) < tube.radius)

    finite = jnp.all(jnp.isfinite(y))
    fluct_step = jnp.where(
        stage2 & ~jnp.isnan(acc.prev_force_right), jnp.abs(f_r - acc.prev_force_right), 0.0
    )
    m = m._replace(
        pitch_sub=smax(m.pitch_sub, jnp.abs(eta2)),
        pitch_uuv=smax(m.pitch_uuv, jnp.abs(q.eta1 - params.uuv.pitch)),
        peak_load=smax(m.peak_load, load),
        peak_gasket_force=smax(m.peak_gasket_force, single),
        load_fluctuation=m.load_fluctuation + fluct_step,
        max_comp_left=jnp.where(
            in_tube, jnp.maximum(m.max_comp_left, aux.comp_left), m.max_comp_left
        ),
        max_comp_right=jnp.where(
            in_tube, jnp.maximum(m.max_comp_right, aux.comp_right), m.max_comp_right
        ),
        min_clearance=jnp.where(stage2, jnp.minimum(m.min_clearance, clearance), m.min_clearance),
        exit_time=jnp.where(exits, t - params.sim.dt * (1 - frac), m.exit_time),
        exit_speed=jnp.where(
            exits, prev_tail_speed + frac * (tail_speed - prev_tail_speed), m.exit_speed
        ),
        wall_time=jnp.where(wall_now, t, m.wall_time),
        wall_side=jnp.where(wall_now, jnp.where(wall_l, 0, 1), m.wall_side),
        wall_gasket=jnp.where(wall_now, wall_index, m.wall_gasket),
        wall_x=jnp.where(wall_now, jnp.where(wall_l, station_l, station_r), m.wall_x),
        lip_time=jnp.where(lip_now, t, m.lip_time),
        lip_side=jnp.where(lip_now, jnp.where(lip_l, 0, 1), m.lip_side),
        bottom_time=_first(m.bottom_time, stage2 & (tail < 0), t),
        return_time=_first(m.return_time, back, t),
        nonfinite_time=_first(m.nonfinite_time, ~finite, t),
        last_finite_time=jnp.where(finite, t, m.last_finite_time),
        last_finite_state=jnp.where(finite, y, m.last_finite_state),
        last_finite_stage=jnp.where(finite, stage_label(switches), m.last_finite_stage),
        stage2_duration=m.stage2_duration + jnp.where(stage2, params.sim.dt, 0.0),
    )
    prev_fr = jnp.where(stage2, f_r, acc.prev_force_right)
    tau_p, tau_f = temperature
    log_dt = jnp.log(params.sim.dt)
    lse_p = jnp.where(
        stage2, jnp.logaddexp(acc.lse_pitch, log_dt + jnp.abs(eta2) / tau_p), acc.lse_pitch
    )
    lse_f = jnp.where(stage2, jnp.logaddexp(acc.lse_load, log_dt + load / tau_f), acc.lse_load)
    # The vibration filter starts at the launch from the wall forces then, at rest:
    # before it, its first stage follows F and its second stays 0.
    forces = jnp.stack([f_l, f_r])
    gain = -jnp.expm1(-params.sim.dt / params.sim.vibration_tau)
    trend, high = vibration_filter(acc.trend, forces, gain)
    trend = jnp.where(switches.locked, jnp.stack([forces, jnp.zeros(2)]), trend)
    vib_sq = acc.vib_sq + jnp.where(stage2, params.sim.dt * high**2, 0.0)
    return Acc(m, prev_fr, tail, tail_speed, lse_p, lse_f, trend, vib_sq)


def finish(acc: Acc, temperature) -> Metrics:
    """Close the accumulators: the smooth maxima of MODEL.md §9.

    P = τ_P log((1/T₂) ∫ exp(|η2|/τ_P) dt) over stage 2 (time-weighted, so it
    does not depend on Δt as Δt → 0). P lies between the mean and the maximum of
    |η2| and tends to the maximum as τ_P → 0; likewise F with τ_F.
    """
    tau_p, tau_f = temperature
    m = acc.m
    has = m.stage2_duration > 0
    log_t2 = jnp.log(jnp.where(has, m.stage2_duration, 1.0))
    soft_p = jnp.where(has, tau_p * (acc.lse_pitch - log_t2), jnp.nan)
    soft_f = jnp.where(has, tau_f * (acc.lse_load - log_t2), jnp.nan)
    t2 = jnp.where(has, m.stage2_duration, 1.0)
    vib = jnp.where(has, jnp.sqrt(acc.vib_sq / t2), jnp.nan)
    return m._replace(
        soft_pitch=soft_p, soft_load=soft_f, vibration_left=vib[0], vibration_right=vib[1]
    )


def vibration_parts(force, stage, dt: float, tau: float):
    """The vibration filter on saved samples (host numpy, for figures): its trend
    F − h and high-pass part h, each (S,) [N], 0 outside stage 2. ``force`` (S,) [N],
    ``stage`` (S,), samples ``dt`` [s] apart. At the rollout's own step it is the
    in-rollout filter; on coarser samples, the same filter on those samples."""
    force, stage = np.asarray(force, np.float64), np.asarray(stage)
    gain = -np.expm1(-dt / tau)
    x = np.zeros(2)
    high = np.zeros_like(force)
    for i, f in enumerate(force):
        if stage[i] == 1:
            x[:] = f, 0.0
            continue
        x[0] += gain * (f - x[0])
        x[1] += gain * (f - x[0] - x[1])
        high[i] = f - x[0] - x[1]
    high = np.where(stage == 2, high, 0.0)
    return np.where(stage == 2, force - high, 0.0), high


def _opt(x, scale=1.0):
    x = float(x)
    return None if not np.isfinite(x) else x * scale


def strikes(m: Metrics, params: Params) -> list[dict]:
    """The safety findings of one run, each with its time and place."""
    out = []
    if np.isfinite(m.wall_time):
        i = int(m.wall_gasket)
        what = "the sub-vehicle touches the tube wall"
        if i >= 0:
            what += f" (gasket {i + 1} is compressed past its natural length)"
        out.append(
            {
                "kind": "wall",
                "time_s": float(m.wall_time),
                "side": SIDES[int(m.wall_side)],
                "gasket": i + 1 if i >= 0 else None,
                "x_m": float(m.wall_x),
                "what": what,
            }
        )
    if np.isfinite(m.lip_time):
        out.append(
            {
                "kind": "lip",
                "time_s": float(m.lip_time),
                "side": SIDES[int(m.lip_side)],
                "x_m": float(params.tube.length),
                "what": "the sub-vehicle touches the tube lip",
            }
        )
    if np.isfinite(m.bottom_time):
        out.append(
            {
                "kind": "bottom",
                "time_s": float(m.bottom_time),
                "x_m": 0.0,
                "what": "the tail reaches the tube bottom before the exit",
            }
        )
    if np.isfinite(m.return_time):
        out.append(
            {
                "kind": "return",
                "time_s": float(m.return_time),
                "x_m": float(params.tube.length),
                "what": "the sub-vehicle comes back through the exit plane",
            }
        )
    if not np.isfinite(m.exit_time):
        out.append(
            {
                "kind": "no_exit",
                "time_s": None,
                "x_m": None,
                "what": "the sub-vehicle never leaves the tube within sim.duration",
            }
        )
    return out


def status(m: Metrics) -> np.ndarray:
    """The status code of each run in ``m`` (numpy int, ``m``'s batch shape)."""
    nonfinite = ~np.isnan(np.asarray(m.nonfinite_time))
    hit = ~np.all([np.isnan(np.asarray(getattr(m, f))) for f in STRIKE_TIMES], axis=0)
    no_exit = np.isnan(np.asarray(m.exit_time))
    return np.select([nonfinite, hit, no_exit], [NONFINITE, STRIKE, NO_EXIT], OK)


# A smooth-contact metric further than this from its hard-contact value is flagged
# wherever a user reads it (simulate, sensitivity).
SMOOTH_HARD_WARN = 0.05


def relative_difference(smooth, hard) -> float | None:
    """(smooth − hard)/|hard|; None where either is missing or not finite, or hard is 0."""
    if smooth is None or hard is None:
        return None
    smooth, hard = float(smooth), float(hard)
    if not (np.isfinite(smooth) and np.isfinite(hard)) or hard == 0.0:
        return None
    return (smooth - hard) / abs(hard)


def summary(m: Metrics, params: Params) -> dict:
    """The §9 metrics as summary.json keys (mm, deg, N, s, m/s); n real gaskets only.

    ``valid`` is true only for a separation without strikes (``status`` "ok").
    """
    n = int(round(float(params.gaskets.count)))
    code = int(status(m))
    return {
        "valid": code == OK,
        "status": STATUS[code],
        "contact": params.sim.contact,
        "pitch_sub_deg": float(np.degrees(m.pitch_sub)),
        "pitch_uuv_deg": float(np.degrees(m.pitch_uuv)),
        "peak_load_N": float(m.peak_load),
        "peak_gasket_force_N": float(m.peak_gasket_force),
        "load_fluctuation_N": float(m.load_fluctuation),
        "vibration_load_left_N": _opt(m.vibration_left),
        "vibration_load_right_N": _opt(m.vibration_right),
        "vibration_load_N": _opt(np.fmax(m.vibration_left, m.vibration_right)),
        "max_compression_left_mm": [float(v) * 1e3 for v in np.asarray(m.max_comp_left)[:n]],
        "max_compression_right_mm": [float(v) * 1e3 for v in np.asarray(m.max_comp_right)[:n]],
        "exit_time_s": _opt(m.exit_time),
        "exit_speed_mps": _opt(m.exit_speed),
        "min_clearance_mm": _opt(m.min_clearance, 1e3),
        "strikes": strikes(m, params),
    }
