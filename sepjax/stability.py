"""How small sim.dt must be for a layout (MODEL.md §7): RK4's stability bound on the
stiffest gasket contact, the accuracy limit the commands warn beyond, and the
warning for a nose that starts out of the tube."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from sepjax.params import Params

# RK4 is stable on the imaginary axis for |λ dt| ≤ 2√2 (an undamped oscillator).
RK4_LIMIT = 2.0 * np.sqrt(2.0)


def _smooth_stiffening() -> float:
    """max over u of σ(u) + u σ'(u) ≈ 1.0998: smooth mode's s_y = σ(δ/ε) raises the
    contact stiffness d(k δ s_y)/dδ to k times this. The maximum is where
    2σ' + u σ'' = 0, i.e. u tanh(u/2) = 2, solved by Newton's method."""
    u = 2.4
    for _ in range(50):
        f, df = u * math.tanh(u / 2) - 2.0, math.tanh(u / 2) + u / (2 * math.cosh(u / 2) ** 2)
        step = f / df
        u -= step
        if abs(step) < 1e-15:
            break
    s = 1.0 / (1.0 + math.exp(-u))
    return s * (1.0 + u * (1.0 - s))


SMOOTH_STIFFENING = _smooth_stiffening()


def stiffest_contact(params: Params) -> tuple[float, int]:
    """Highest natural frequency [rad/s] of the sub-vehicle on its gaskets, and the count.

    Every gasket of the layout on both walls in contact (as at the start of
    stage 2, when all are preloaded), lateral and pitch modes coupled, each body
    pair on its reduced mass and inertia; the sub-vehicle is scanned through
    the tube so the lever arms of the stiffest position count.
    """
    g, s, u, t = params.gaskets, params.sub, params.uuv, params.tube
    n = int(np.ceil(np.max(g.count) - 1e-9))
    walls = [g.stiffness] + ([] if g.stiffness_right is None else [g.stiffness_right])
    k = max(float(np.max(w)) for w in walls) * (SMOOTH_STIFFENING if params.sim.smooth else 1.0)
    if g.positions is None:
        x = float(np.min(g.first)) + np.arange(n) * float(np.min(g.spacing))
    else:
        x = np.asarray(g.positions, np.float64).reshape(-1, g.max_count)[0, :n]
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


# Accuracy, not stability: at least 2π/0.25 ≈ 25 steps per period of the
# stiffest contact mode. Measured on the default case (hard contact, 1 s,
# against dt = 5e-5 s): at ω·dt = 0.16 every peak metric lies within 0.7 % and
# the load fluctuation within 4 %; at 0.32 the fluctuation is 9 % low; at 1.6
# (dt = 1e-2 s, still stable) the peak gasket force is 6 % off and the
# fluctuation 40 % low. The hard switches, not RK4's own error, set the scale.
ACCURACY_LIMIT = 0.25


# A nose further out of the tube than this at the start is warned of.
NOSE_OUT_WARN = 1e-3  # m


def nose_out_warning(params: Params) -> str | None:
    """A one-line warning when the sub-vehicle's nose starts out of the tube, else None.

    The model runs (the exposed length is clamped), but it has no hydrodynamics on
    the sub-vehicle before the launch (MODEL.md §4.6): a body that starts partly
    in the water is outside what it describes."""
    s, t = params.sub, params.tube
    body = float(np.max(s.tail_length + s.head_length))
    out = body - float(np.min(t.length))
    if out <= NOSE_OUT_WARN:
        return None
    return (
        f"the sub-vehicle's nose starts {out:.4g} m out of the tube (sub.tail_length + "
        f"sub.head_length = {body:.4g} m, tube.length = {float(np.min(t.length)):.4g} m); "
        "the model has no hydrodynamics on it before the launch (MODEL.md §4.6)"
    )


def coarse_step(params: Params) -> str | None:
    """A one-line warning when sim.dt is stable but too coarse for the contact, else None."""
    omega, _ = stiffest_contact(params)
    dt = float(np.max(params.sim.dt))
    if omega * dt <= ACCURACY_LIMIT:
        return None
    return (
        f"sim.dt = {dt:g} s is stable but coarse: ω·dt = {omega * dt:.3g} on the stiffest gasket "
        f"contact ({omega:.4g} rad/s); results resolve it for ω·dt <= {ACCURACY_LIMIT:g}, "
        f"i.e. sim.dt <= {ACCURACY_LIMIT / omega:.2g} s (compare dt and dt/2 with "
        "`sepjax simulate --check-dt`)"
    )
