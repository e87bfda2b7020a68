"""An independent formulation of the separation model for cross-checking.

Plain numpy, absolute coordinates: each body's centroid (X, Y) and angle θ in
the inertial frame A, Newton–Euler per body, forces built from vectors in A
(the JAX code works in relative coordinates with B-frame components). Stage 1
is one composite rigid body about its common centre of mass. Hard contact
only; integrated by ``scipy.integrate.solve_ivp`` in segments between the
discrete switches (lock release, thrust end, tube exit).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def cross(a, b):
    return a[0] * b[1] - a[1] * b[0]


def perp(v):
    """k × v."""
    return np.array([-v[1], v[0]])


class Reference:
    def __init__(self, p):
        """``p`` is a sepjax Params (only its numbers are read)."""
        f = lambda x: float(np.asarray(x))  # noqa: E731
        u, s, t, g, la, e = p.uuv, p.sub, p.tube, p.gaskets, p.launch, p.env
        self.m_u, self.J_u, self.V_u = f(u.mass), f(u.inertia), f(u.volume)
        self.S, self.l_u, self.cmq = f(u.ref_area), f(u.ref_length), f(u.cmq)
        self.cl, self.cd, self.cm = (np.asarray(c, float) for c in (u.cl, u.cd, u.cm))
        self.T, self.M_e = f(u.thrust), f(u.elevator_moment)
        self.m_s, self.J_s, self.R_s = f(s.mass), f(s.inertia), f(s.radius)
        self.l1, self.l2 = f(s.tail_length), f(s.head_length)
        self.C_dc, self.C_dx = f(s.crossflow_cd), f(s.axial_cd)
        if s.added_mass or np.any(np.asarray(u.added_mass) != 0):
            raise ValueError("the reference model has no added mass: switch it off")
        self.C_Nn, self.S_f, self.C_Lf = f(s.nose_lift_slope), f(s.fin_area), f(s.fin_lift_slope)
        self.r_la = np.array([f(t.x), f(t.y)])
        self.R_la, self.L = f(t.radius), f(t.length)
        self.flooded = bool(t.flooded)
        n = int(round(f(g.count)))
        self.x_i = f(g.first) + np.arange(n) * f(g.spacing)
        self.k = f(g.stiffness)
        self.l_e = self.R_la - self.R_s + f(g.preload)
        self.f, self.t0, self.th = f(la.force), f(la.time), f(la.duration)
        self.rho, self.g = f(e.rho), f(e.g)
        self.V_s = np.pi * self.R_s**2 * (self.l1 + self.l2)
        self.nodes, self.weights = np.polynomial.legendre.leggauss(int(p.sim.quadrature_nodes))
        self.p0 = self.r_la + np.array([0.0, self.l1])  # locked sub centroid in B
        self.eta10 = f(u.pitch)
        alpha0 = f(u.alpha)
        self.v0 = f(u.speed) * np.array([np.cos(self.eta10 - alpha0), np.sin(self.eta10 - alpha0)])

    # --- forces in A --------------------------------------------------------
    def uuv_loads(self, r_u, th_u, v_u, w_u):
        """Weight, buoyancy, hydrodynamics, engine, elevator: force at r_u and moment."""
        e_x = rot(th_u) @ [1.0, 0.0]
        e_y = perp(e_x)
        V = np.hypot(*v_u)
        F = np.array([0.0, (self.rho * self.V_u - self.m_u) * self.g]) + self.T * e_x
        M = self.M_e
        if V > 0:
            alpha = np.arctan2(-(v_u @ e_y), v_u @ e_x)
            q = 0.5 * self.rho * V**2 * self.S
            vhat = v_u / V
            F = F - np.polyval(self.cd[::-1], alpha) * q * vhat
            F = F + np.polyval(self.cl[::-1], alpha) * q * perp(vhat)
            M += np.polyval(self.cm[::-1], alpha) * q * self.l_u
        M += 0.5 * self.rho * V * self.S * self.l_u**2 * self.cmq * w_u
        return F, M

    def sub_buoyancy(self, th_s, xi_e, locked):
        e = np.array([np.cos(th_s), np.sin(th_s)])
        if self.flooded:
            B, xi_b = self.rho * self.g * self.V_s, 0.5 * (self.l2 - self.l1)
        else:
            B = 0.0 if locked else self.rho * self.g * np.pi * self.R_s**2 * (self.l2 - xi_e)
            xi_b = 0.5 * (xi_e + self.l2)
        F = np.array([0.0, B])
        return F, cross(xi_b * e, F)

    def tube_pose(self, r_u, th_u):
        o_C = r_u + rot(th_u) @ self.r_la
        e_xC = rot(th_u) @ [0.0, 1.0]
        e_yC = rot(th_u) @ [-1.0, 0.0]
        return o_C, e_xC, e_yC

    def relative(self, Y):
        """(x_s, y_s, η2) of the sub in the tube frame."""
        r_u, th_u, r_s, th_s = Y[0:2], Y[2], Y[3:5], Y[5]
        o_C, e_xC, e_yC = self.tube_pose(r_u, th_u)
        d = r_s - o_C
        return d @ e_xC, d @ e_yC, th_s - th_u - np.pi / 2

    def free_rhs(self, t, Y, thrust, tube):
        r_u, th_u, r_s, th_s = Y[0:2], Y[2], Y[3:5], Y[5]
        v_u, w_u, v_s, w_s = Y[6:8], Y[8], Y[9:11], Y[11]
        F_u, M_u = self.uuv_loads(r_u, th_u, v_u, w_u)
        F_s = np.array([0.0, -self.m_s * self.g])
        M_s = 0.0
        e = np.array([np.cos(th_s), np.sin(th_s)])
        n = perp(e)
        o_C, e_xC, e_yC = self.tube_pose(r_u, th_u)
        x_s, _, _ = self.relative(Y)
        cos2 = e @ e_xC
        xi_e = np.clip((self.L - x_s) / cos2, -self.l1, self.l2)

        def on_sub(F, P):
            nonlocal F_s, M_s
            F_s = F_s + F
            M_s += cross(P - r_s, F)

        def interaction(F, P):  # F on the sub at P, −F on the UUV at P
            nonlocal F_u, M_u
            on_sub(F, P)
            F_u = F_u - F
            M_u += cross(P - r_u, -F)

        Fb, Mb = self.sub_buoyancy(th_s, xi_e, False)
        F_s, M_s = F_s + Fb, M_s + Mb
        # Exposed-length cross-flow and nose drag.
        if xi_e < self.l2:
            half = 0.5 * (self.l2 - xi_e)
            xi = xi_e + half * (self.nodes + 1)
            w = v_s @ n + w_s * xi
            nrm = -self.rho * self.R_s * self.C_dc * w * np.abs(w)
            F_s = F_s + half * np.sum(self.weights * nrm) * n
            M_s += half * np.sum(self.weights * xi * nrm)
            u = v_s @ e
            F_s = F_s - 0.5 * self.rho * self.C_dx * np.pi * self.R_s**2 * u * abs(u) * e
            # Slender-body potential term at the nose: ½ρV² A C_Nα · ½ sin 2α.
            for xi_p, area, slope, out in (
                (self.l2, np.pi * self.R_s**2, self.C_Nn, True),
                (-self.l1, self.S_f, self.C_Lf, (self.L - x_s) / cos2 < -self.l1),
            ):
                w_p = v_s @ n + w_s * xi_p
                a = np.arctan2(-w_p, u)
                q = 0.5 * self.rho * (u * u + w_p * w_p)
                N = q * area * slope * 0.5 * np.sin(2 * a)
                if out:
                    F_s = F_s + N * n
                    M_s += xi_p * N
        if thrust and tube:
            interaction(self.f * e, r_s - self.l1 * e)
        if tube:
            for side in (+1.0, -1.0):  # left wall y_C = +R_la, right wall y_C = −R_la
                base = r_s + side * self.R_s * n
                for x_i in self.x_i:
                    lam = (x_i - (base - o_C) @ e_xC) / cos2
                    P = base + lam * e
                    y_c = (P - o_C) @ e_yC
                    delta = side * (y_c - side * (self.R_la - self.l_e))
                    if delta > 0 and -self.l1 < lam < self.l2:
                        interaction(-side * self.k * delta * e_yC, P)
        acc = np.concatenate([F_u / self.m_u, [M_u / self.J_u], F_s / self.m_s, [M_s / self.J_s]])
        return np.concatenate([Y[6:], acc])

    # --- stage 1: one rigid body --------------------------------------------
    def composite(self, Z):
        """Both bodies' absolute state from the composite (r_c, θ_u, v_c, ω)."""
        r_c, th, v_c, w = Z[0:2], Z[2], Z[3:5], Z[5]
        M = self.m_u + self.m_s
        d_s = rot(th) @ self.p0
        r_u = r_c - self.m_s / M * d_s
        r_s = r_u + d_s
        v_u = v_c + w * perp(r_u - r_c)
        v_s = v_c + w * perp(r_s - r_c)
        return np.concatenate([r_u, [th], r_s, [th + np.pi / 2], v_u, [w], v_s, [w]])

    def locked_rhs(self, t, Z):
        Y = self.composite(Z)
        r_u, th, r_s = Y[0:2], Y[2], Y[3:5]
        r_c, w = Z[0:2], Z[5]
        F_u, M_u = self.uuv_loads(r_u, th, Y[6:8], w)
        F_s = np.array([0.0, -self.m_s * self.g])
        Fb, Mb = self.sub_buoyancy(th + np.pi / 2, self.l2, True)
        J = (
            self.J_u
            + self.J_s
            + self.m_u * np.sum((r_u - r_c) ** 2)
            + self.m_s * np.sum((r_s - r_c) ** 2)
        )
        M = M_u + cross(r_u - r_c, F_u) + cross(r_s - r_c, F_s + Fb) + Mb
        a = (F_u + F_s + Fb) / (self.m_u + self.m_s)
        return np.concatenate([Z[3:5], [w], a, [M / J]])

    def to_q(self, Y):
        x_s, y_s, eta2 = self.relative(Y)
        r_u, th_u = Y[0:2], Y[2]
        return np.array([r_u[0], r_u[1], th_u, x_s, y_s, eta2])

    def run(self, t_eval, rtol=1e-10, atol=1e-12):
        """q at the times ``t_eval`` (sorted, starting at 0): array (len, 6)."""
        t_eval = np.asarray(t_eval)
        t_end = t_eval[-1]
        out = np.zeros((len(t_eval), 6))
        kw = dict(method="DOP853", rtol=rtol, atol=atol)
        M = self.m_u + self.m_s
        d_s = rot(self.eta10) @ self.p0
        r_c0 = self.m_s / M * d_s
        Z0 = np.concatenate([r_c0, [self.eta10], self.v0, [0.0]])
        sel = t_eval <= self.t0
        sol = solve_ivp(self.locked_rhs, (0, self.t0), Z0, t_eval=t_eval[sel], **kw)
        out[sel] = [self.to_q(self.composite(z)) for z in sol.y.T]
        Y = self.composite(sol.y[:, -1])

        def exit_event(t, Y, *a):
            x_s, _, eta2 = self.relative(Y)
            return x_s - self.l1 * np.cos(eta2) - self.L

        exit_event.terminal = True
        exit_event.direction = 1
        t = self.t0
        segments = [(self.t0 + self.th, True, True), (t_end, False, True)]
        for t_stop, thrust, tube in segments:
            sel = (t_eval > t) & (t_eval <= t_stop)
            sol = solve_ivp(
                self.free_rhs,
                (t, t_stop),
                Y,
                t_eval=t_eval[sel],
                args=(thrust, tube),
                events=exit_event if tube else None,
                **kw,
            )
            k = sol.y.shape[1]
            out[np.flatnonzero(sel)[:k]] = [self.to_q(y) for y in sol.y.T]
            Y, t = sol.y[:, -1] if sol.status != 1 else sol.y_events[0][0], sol.t[-1]
            if sol.status == 1:  # exited: the rest without the tube
                t = sol.t_events[0][0]
                sel = (t_eval > t) & (t_eval <= t_end)
                sol = solve_ivp(
                    self.free_rhs, (t, t_end), Y, t_eval=t_eval[sel], args=(False, False), **kw
                )
                out[sel] = [self.to_q(y) for y in sol.y.T]
                break
        return out
