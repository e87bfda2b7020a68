"""The separation model as scalar numba code: a fixed-step RK4 loop.

The same equations as ``sepjax.dynamics`` (MODEL.md §4–5, §7), written the
way a careful user would write them for numba: one flat parameter vector,
loops over the gasket slots and the quadrature nodes, per-step switches.
Either contact mode, as ``params.sim.contact`` says (``HARD`` in the vector):
hard contact's unit steps and clamp, or smooth contact's logistic steps and
softplus-rounded clamp (``sepjax.geometry.step`` and ``clamp``).
It has no metrics, no added mass and no nose lift: it is sepjax's model
under ``benchmarks.peers.PEER_CASE``, and serves there as a speed and
accuracy peer.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# indices into the flat parameter vector
(
    RHO,
    G,
    MU,
    JU,
    VU,
    SU,
    LU,
    T,
    MDE,
    CMQ,
    MS,
    JS,
    RS,
    L1,
    L2,
    CDC,
    CDX,
    XLA,
    YLA,
    RLA,
    LLA,
    KE,
    D0,
    F,
    EPSD,
    EPSX,
    FLOOD,
    FIRST,
    SPACING,
    COUNT,
    HARD,
    NP,
) = range(32)


def pack(params):
    """(P, cl, cd, cm, nodes, weights, nmax) for one concrete sepjax Params (either contact mode)."""
    u, s, t, g, la, e = (
        params.uuv,
        params.sub,
        params.tube,
        params.gaskets,
        params.launch,
        params.env,
    )
    p = np.zeros(NP)
    vals = {
        RHO: e.rho,
        G: e.g,
        MU: u.mass,
        JU: u.inertia,
        VU: u.volume,
        SU: u.ref_area,
        LU: u.ref_length,
        T: u.thrust,
        MDE: u.elevator_moment,
        CMQ: u.cmq,
        MS: s.mass,
        JS: s.inertia,
        RS: s.radius,
        L1: s.tail_length,
        L2: s.head_length,
        CDC: s.crossflow_cd,
        CDX: s.axial_cd,
        XLA: t.x,
        YLA: t.y,
        RLA: t.radius,
        LLA: t.length,
        KE: g.stiffness,
        D0: g.preload,
        F: la.force,
        EPSD: params.sim.eps_compression,
        EPSX: params.sim.eps_station,
        FLOOD: 1.0 if t.flooded else 0.0,
        FIRST: g.first,
        SPACING: g.spacing,
        COUNT: g.count,
        HARD: 0.0 if params.sim.smooth else 1.0,
    }
    for k, v in vals.items():
        p[k] = float(np.asarray(v))
    nodes, weights = np.polynomial.legendre.leggauss(params.sim.quadrature_nodes)
    return (
        p,
        np.asarray(u.cl, float),
        np.asarray(u.cd, float),
        np.asarray(u.cm, float),
        nodes,
        weights,
        int(g.max_count),
    )


@njit(cache=True)
def _sig(x):
    return 1.0 / (1.0 + math.exp(-x))


@njit(cache=True)
def _softplus(x):
    return max(x, 0.0) + math.log1p(math.exp(-abs(x)))


@njit(cache=True)
def _step(z, width, hard):
    """sepjax.geometry.step: H(z) in hard contact, σ(z/width) in smooth."""
    if hard:
        return 1.0 if z > 0.0 else 0.0
    return _sig(z / width)


@njit(cache=True)
def _clamp(x, lo, hi, width, hard):
    """sepjax.geometry.clamp: clip in hard contact, the softplus-rounded clamp in smooth."""
    if hard:
        return min(max(x, lo), hi)
    x = lo + width * _softplus((x - lo) / width)
    return hi - width * _softplus((hi - x) / width)


@njit(cache=True)
def _poly(c, x):
    r = 0.0
    for k in range(c.shape[0] - 1, -1, -1):
        r = r * x + c[k]
    return r


@njit(cache=True)
def rhs(y, locked, thrust, latched, p, cl, cd, cm, nodes, weights, nmax):
    out = np.empty(12)
    eta1, w1 = y[2], y[8]
    c1, s1 = math.cos(eta1), math.sin(eta1)
    ub, wb = c1 * y[6] + s1 * y[7], -s1 * y[6] + c1 * y[7]
    sp2 = ub * ub + wb * wb
    al = math.atan2(-wb, ub)
    qinf = 0.5 * p[RHO] * sp2
    lift = _poly(cl, al) * qinf * p[SU]
    drag = _poly(cd, al) * qinf * p[SU]
    ca, sa = math.cos(al), math.sin(al)
    mh = (
        _poly(cm, al) * qinf * p[SU] * p[LU]
        + 0.5 * p[RHO] * math.sqrt(sp2) * p[SU] * p[LU] ** 2 * p[CMQ] * w1
    )
    bu = p[RHO] * p[G] * p[VU]
    fux = -p[MU] * p[G] * s1 + (-drag * ca + lift * sa) + bu * s1 + p[T]
    fuy = -p[MU] * p[G] * c1 + (drag * sa + lift * ca) + bu * c1
    mu_ = p[MDE] + mh
    area = math.pi * p[RS] ** 2
    if locked:
        px, py = p[XLA], p[YLA] + p[L1]
        gsx, gsy = -p[MS] * p[G] * s1, -p[MS] * p[G] * c1
        if p[FLOOD] > 0.5:
            mag = p[RHO] * p[G] * area * (p[L1] + p[L2])
        else:
            mag = 0.0
        xib = 0.5 * (p[L2] - p[L1]) if p[FLOOD] > 0.5 else 0.5 * (p[L1] + p[L2])
        bsx, bsy = mag * s1, mag * c1
        m = p[MU] + p[MS]
        j = p[JU] + p[JS] + p[MS] * (px * px + py * py)
        fx = fux + gsx + bsx + p[MS] * w1 * w1 * px
        fy = fuy + gsy + bsy + p[MS] * w1 * w1 * py
        mom = mu_ + (px * gsy - py * gsx) + (px * bsy - (py + xib) * bsx)
        e1 = (mom + p[MS] * (py * fx / m - px * fy / m)) / (
            j - p[MS] ** 2 * (py * py / m + px * px / m)
        )
        ax, ay = (fx + p[MS] * e1 * py) / m, (fy - p[MS] * e1 * px) / m
        out[0], out[1], out[2] = y[6], y[7], y[8]
        out[3] = out[4] = out[5] = 0.0
        out[6], out[7], out[8] = c1 * ax - s1 * ay, s1 * ax + c1 * ay, e1
        out[9] = out[10] = out[11] = 0.0
        return out
    xs, ys, eta2 = y[3], y[4], y[5]
    c2, s2 = math.cos(eta2), math.sin(eta2)
    t2 = s2 / c2
    le = p[RLA] - p[RS] + p[D0]
    hard = p[HARD] > 0.5
    fyc, msub, muuv = 0.0, 0.0, 0.0
    if not latched:
        for i in range(nmax):
            wi = 1.0 if i + 1 <= p[COUNT] + 1e-9 else 0.0
            if wi == 0.0:
                continue
            xi = p[FIRST] + i * p[SPACING]
            rise = (xi - xs) * t2
            dl = le - p[RLA] + ys + rise + p[RS] / c2
            dr = le - p[RLA] - ys - rise + p[RS] / c2
            along = (xi - xs) / c2
            xl, xr = along + p[RS] * t2, along - p[RS] * t2
            onl = _step(xl + p[L1], p[EPSX], hard) * _step(p[L2] - xl, p[EPSX], hard)
            onr = _step(xr + p[L1], p[EPSX], hard) * _step(p[L2] - xr, p[EPSX], hard)
            fl = p[KE] * wi * onl * _step(dl, p[EPSD], hard) * dl
            fr = p[KE] * wi * onr * _step(dr, p[EPSD], hard) * dr
            fy = fr - fl
            fyc += fy
            msub += (xi - xs) * fy
            muuv -= (p[YLA] + xi) * fy
    tcx, tcy, tmu = 0.0, 0.0, 0.0
    if thrust and not latched:
        tcx, tcy = p[F] * c2, p[F] * s2
        tpx, tpy = xs - p[L1] * c2, ys - p[L1] * s2
        tbx, tby = p[XLA] - tpy, p[YLA] + tpx
        tmu = -tbx * tcx - tby * tcy  # cross(t_point_b, −c_to_b(t_force_c))
    fintx, finty = -(fyc + tcy), tcx
    aux, auy = (fux - fintx) / p[MU], (fuy - finty) / p[MU]
    e1 = (mu_ + muuv + tmu) / p[JU]
    raw = (p[LLA] - xs) / c2
    w = p[EPSX]
    xe = _clamp(raw, -p[L1], p[L2], w, hard)
    pbx, pby = p[XLA] - ys, p[YLA] + xs
    vx = ub + w1 * (-pby) - y[10]
    vy = wb + w1 * pbx + y[9]
    exx, exy, eyx, eyy = -s2, c2, -c2, -s2
    uu = vx * exx + vy * exy
    w0 = vx * eyx + vy * eyy
    om = w1 + y[11]
    half = 0.5 * (p[L2] - xe)
    normal, hmom = 0.0, 0.0
    for k in range(nodes.shape[0]):
        xi = xe + half * (nodes[k] + 1.0)
        ww = w0 + om * xi
        nn = -p[RHO] * p[RS] * p[CDC] * ww * abs(ww)
        normal += weights[k] * nn
        hmom += weights[k] * xi * nn
    normal *= half
    hmom *= half
    expo = _step(p[L2] - raw, w, hard)
    axial = -0.5 * p[RHO] * p[CDX] * area * uu * abs(uu) * expo
    hx, hy = axial * exx + normal * eyx, axial * exy + normal * eyy
    if p[FLOOD] > 0.5:
        mag = p[RHO] * p[G] * area * (p[L1] + p[L2])
        xib = 0.5 * (p[L2] - p[L1])
    else:
        mag = p[RHO] * p[G] * area * (p[L2] - xe)
        xib = 0.5 * (xe + p[L2])
    bx, by, bm = mag * s1, mag * c1, -xib * mag * math.sin(eta1 + eta2)
    asx = (-p[MS] * p[G] * s1 + hx + bx + fintx) / p[MS]
    asy = (-p[MS] * p[G] * c1 + hy + by + finty) / p[MS]
    wdot = (hmom + bm + msub) / p[JS]
    kx = -2 * w1 * y[9] - e1 * pby - w1 * w1 * pbx
    ky = -2 * w1 * y[10] + e1 * pbx - w1 * w1 * pby
    rx, ry = asx - aux - kx, asy - auy - ky
    for i in range(6):
        out[i] = y[6 + i]
    out[6], out[7], out[8] = c1 * aux - s1 * auy, s1 * aux + c1 * auy, e1
    out[9], out[10], out[11] = ry, -rx, wdot - e1
    return out


@njit(cache=True)
def rollout(y0, dt, n_steps, k0, k1, save_every, p, cl, cd, cm, nodes, weights, nmax):
    """Fixed-step RK4 with the switches of MODEL.md §7; returns the saved states."""
    y = y0.copy()
    out = np.empty((n_steps // save_every + 1, 12))
    latched = False
    for k in range(n_steps):
        if k % save_every == 0:
            out[k // save_every] = y
        locked = k < k0
        thrust = (k >= k0) and (k < k1)
        tail = y[3] - p[L1] * math.cos(y[5])
        latched = latched or ((not locked) and tail >= p[LLA])
        a1 = rhs(y, locked, thrust, latched, p, cl, cd, cm, nodes, weights, nmax)
        a2 = rhs(y + 0.5 * dt * a1, locked, thrust, latched, p, cl, cd, cm, nodes, weights, nmax)
        a3 = rhs(y + 0.5 * dt * a2, locked, thrust, latched, p, cl, cd, cm, nodes, weights, nmax)
        a4 = rhs(y + dt * a3, locked, thrust, latched, p, cl, cd, cm, nodes, weights, nmax)
        y = y + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    out[-1] = y
    return out
