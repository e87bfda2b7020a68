"""The same model for adaptive and library integrators (scipy, diffrax).

The per-step switches of MODEL.md §7 become three time segments (locked,
thrust, free) with the lock and thrust constant in each; stage 3 latches from
the state (tail past the exit plane). In smooth mode nothing acts at the exit
by then (the top gasket is 0.2 m below the tail), so the state-based latch
is continuous in practice.
"""

from __future__ import annotations

import numpy as np


def segments(params):
    t0 = float(params.launch.time)
    t1 = t0 + float(params.launch.duration)
    return [
        (0.0, t0, True, False),
        (t0, t1, False, True),
        (t1, float(params.sim.duration), False, False),
    ]


def scipy_solve(params, rhs, packed, ts, *, rtol=1e-8, atol=1e-10):
    """solve_ivp RK45 over the segments; returns (y at ts (len(ts), 12), RHS evaluations)."""
    from scipy.integrate import solve_ivp

    from benchmarks.peers.numba_model import L1, LLA

    p = packed[0]
    y = np.asarray(_y0(params))
    out, nfev = [], 0
    for a, b, locked, thrust in segments(params):

        def f(t, yy, locked=locked, thrust=thrust):
            latched = (not locked) and (yy[3] - p[L1] * np.cos(yy[5]) >= p[LLA])
            return rhs(yy, locked, thrust, latched, *packed)

        mask = (ts >= a) & ((ts < b) | (b == ts[-1]))
        sol = solve_ivp(f, (a, b), y, method="RK45", rtol=rtol, atol=atol, t_eval=ts[mask])
        out.append(sol.y.T)
        nfev += sol.nfev
        y = sol.y[:, -1] if sol.t[-1] == b else _end(f, a, b, y, rtol, atol)
    return np.concatenate(out), nfev


def _end(f, a, b, y, rtol, atol):
    from scipy.integrate import solve_ivp

    return solve_ivp(f, (a, b), y, method="RK45", rtol=rtol, atol=atol).y[:, -1]


def _y0(params):
    from sepjax.integrate import initial_state

    return initial_state(params)


def diffrax_solver(params, ts, *, adaptive: bool, dt=1e-4, rtol=1e-8, atol=1e-10):
    """A jitted function params → y at ts, with diffrax's Tsit5 on sepjax's vector field."""
    import diffrax
    import jax
    import jax.numpy as jnp

    from sepjax import geometry as geo
    from sepjax.dynamics import Switches, vector_field

    segs = segments(params)

    def field(t, y, args):
        p, locked, thrust = args
        tail = geo.tail_station(y[3], y[5], p)
        latched = ~locked & (tail >= p.tube.length)
        return vector_field(t, y, (p, Switches(locked, thrust, latched)))

    term = diffrax.ODETerm(field)
    solver = diffrax.Tsit5()
    ts = np.asarray(ts)

    @jax.jit
    def run(p):
        y = _y0(p)
        outs = []
        for a, b, locked, thrust in segs:
            mask = (ts >= a) & ((ts < b) | (b == ts[-1]))
            save = jnp.asarray(np.append(ts[mask], b) if ts[mask][-1] != b else ts[mask])
            ctrl = (
                diffrax.PIDController(rtol=rtol, atol=atol)
                if adaptive
                else diffrax.ConstantStepSize()
            )
            sol = diffrax.diffeqsolve(
                term,
                solver,
                a,
                b,
                dt,
                y,
                args=(p, jnp.array(locked), jnp.array(thrust)),
                saveat=diffrax.SaveAt(ts=save),
                stepsize_controller=ctrl,
                max_steps=2_000_000,
            )
            ys = sol.ys
            y = ys[-1]
            outs.append(ys[: int(mask.sum())])
        return jnp.concatenate(outs)

    return run
