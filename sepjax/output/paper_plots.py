"""Figures of ``sepjax reproduce``, analogous to the paper's Figs. 8–14."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sepjax import geometry as geo  # noqa: E402
from sepjax import kinematics as kin  # noqa: E402
from sepjax import metrics as mx  # noqa: E402
from sepjax.output.files import save_figure  # noqa: E402
from sepjax.output.plots import gasket_colours, limit_line, stage_lines  # noqa: E402


def _label(case):
    _, n, k = case
    return f"n={n}, k_e={k:.3g} N/m"


def compression_limits(ax, params):
    """The preload δ0 and the allowable compression (the natural length) [mm]."""
    preload, allowable = 1e3 * float(params.gaskets.preload), 1e3 * float(params.natural_length)
    limit_line(ax, preload, f"preload {preload:.3g} mm")
    limit_line(ax, allowable, f"allowable {allowable:.3g} mm", above=False)


def _runs(res, i):
    tr = res.trajectory
    return (
        np.asarray(tr.t[i]),
        np.asarray(tr.y[i]),
        np.asarray(tr.stage[i]),
        np.asarray(tr.compression_left[i]),
        np.asarray(tr.compression_right[i]),
        np.asarray(tr.force_left[i]),
        np.asarray(tr.force_right[i]),
    )


def fig8(out: Path, res, params, cases, idx):
    """Each gasket's compression against the sub-vehicle's relative displacement."""
    fig, axs = plt.subplots(
        2, len(idx), figsize=(4.4 * len(idx) + 1, 6.5), sharey="row", layout="constrained"
    )
    n_max = max(int(cases[i][1]) for i in idx)
    colours = gasket_colours(fig, axs, n_max)
    for col, i in enumerate(idx):
        t, y, st, cl, cr, *_ = _runs(res, i)
        n = int(cases[i][1])
        x_s = kin.part(y, "x_s")
        gamma = (x_s - x_s[0]) / float(params[i].tube.length)
        inside = st == 2
        for row, (c, side) in enumerate(((cl, "left"), (cr, "right"))):
            ax = axs[row, col]
            for g in range(n):
                ax.plot(gamma[inside], c[inside, g] * 1e3, lw=0.7, color=colours[g])
            compression_limits(ax, params[i])
            ax.set_title(f"{side}, {_label(cases[i])}", fontsize=9)
            ax.set_xlabel("γ_t = relative displacement / L_la")
            ax.set_ylabel("compression [mm]")
            ax.grid(alpha=0.3)
    save_figure(fig, out / "fig08_compression.png")
    return fig


def forces(out: Path, res, cases, idx, name):
    fig, axs = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for i in idx:
        t, y, st, cl, cr, fl, fr = _runs(res, i)
        inside = st == 2
        axs[0].plot(t[inside], fl[inside] / 1e3, label=_label(cases[i]))
        axs[1].plot(t[inside], fr[inside] / 1e3, label=_label(cases[i]))
    _finish_pair(
        fig, axs, ("combined left F_L", "combined right F_R"), "t [s]", "force [kN]", out / name
    )


def fig14(out: Path, res, params, cases, idx):
    """Each wall's combined force with its vibration trend (top) and the high-pass
    part whose RMS is the vibration load (bottom), MODEL.md §9."""
    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True, sharey="row")
    for i in idx:
        t, y, st, cl, cr, fl, fr = _runs(res, i)
        inside = st == 2
        dt = float(t[1] - t[0])
        tau = float(params[i].sim.vibration_tau)
        for col, f in enumerate((fl, fr)):
            trend, high = mx.vibration_parts(f, st, dt, tau)
            (line,) = axs[0, col].plot(t[inside], f[inside] / 1e3, lw=0.9, label=_label(cases[i]))
            axs[0, col].plot(
                t[inside], trend[inside] / 1e3, lw=0.8, ls="--", color=line.get_color()
            )
            # the legend's RMS is the run's metric, taken at every RK4 step
            rms = float((res.metrics.vibration_left, res.metrics.vibration_right)[col][i])
            axs[1, col].plot(
                t[inside],
                high[inside] / 1e3,
                lw=0.7,
                color=line.get_color(),
                label=f"{_label(cases[i])}: vibration load {rms:.3g} N",
            )
    for col, side in enumerate(("left F_L", "right F_R")):
        axs[0, col].set_title(f"combined {side} (dashed: its trend)")
        axs[1, col].set_title(
            f"{side.split()[0]} wall: vibration part (high-pass, τ_v = {tau * 1e3:g} ms)"
        )
        axs[1, col].set_xlabel("t [s]")
        for ax in axs[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    axs[0, 0].set_ylabel("force [kN]")
    axs[1, 0].set_ylabel("high-pass force [kN]")
    fig.tight_layout()
    save_figure(fig, out / "fig14_forces.png")
    return fig


def _finish_pair(fig, axs, titles, xlabel, ylabel, path):
    """Label, grid and save a left/right pair of panels."""
    for ax, title in zip(axs, titles):
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def motion(out: Path, res, cases, idx, cols, labels, name, scale, *, in_tube=False, params=None):
    """State components against time; ``in_tube`` keeps stages 1–2 only (the
    sub-vehicle's tube-frame motion, which after the exit runs off to metres), and
    with ``params`` draws the tube exit on x_s and the walls (± the radial gap) on
    y_s: the wall holds the body only where it is inside, so near the exit the
    centroid's y_s may pass the gap."""
    fig, axs = plt.subplots(2, len(cols) // 2, figsize=(4 * len(cols) // 2, 6.5), sharex=True)
    t_end = 0.0
    for i in idx:
        t, y, st, *_ = _runs(res, i)
        keep = st <= 2 if in_tube else np.ones_like(st, bool)
        t_end = max(t_end, float(t[keep][-1]))
        for ax, c, s in zip(axs.flat, cols, scale):
            ax.plot(t, np.where(keep, kin.part(y, c) * s, np.nan), label=_label(cases[i]), lw=1)
    t, _, st, *_ = _runs(res, idx[0])
    for ax, lab in zip(axs.flat, labels):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        stage_lines(ax, t, st)
        if in_tube:
            ax.set_xlim(0.0, t_end)
    if in_tube and params is not None:
        gap = 1e3 * float(params.tube.radius - params.sub.radius)
        for ax, c in zip(axs.flat, cols):
            if c == "x_s":
                limit_line(ax, float(params.tube.length), "tube exit")
            elif c == "y_s":
                limit_line(ax, gap, f"wall (gap {gap:.3g} mm, inside the tube)")
                limit_line(ax, -gap, "wall", above=False)
    for ax in axs[-1]:
        ax.set_xlabel("t [s]")
    axs.flat[0].legend(fontsize=7)
    if in_tube:
        fig.suptitle("sub-vehicle in the tube, until the exit", fontsize=10)
    fig.tight_layout()
    save_figure(fig, out / name)
    return fig


def fig12(out: Path, res, params, cases, idx):
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    for i in idx:
        n = int(cases[i][1])
        g = params[i].gaskets
        x = np.asarray(geo.slot_positions(g))[:n] / float(params[i].tube.length)
        for ax, field in zip(axs, ("max_comp_left", "max_comp_right")):
            v = np.asarray(getattr(res.metrics, field)[i])[:n] * 1e3
            ax.plot(x, v, "o-", ms=3, label=_label(cases[i]))
    for ax in axs:
        compression_limits(ax, params[idx[0]])
    titles = ("maximum compression, left gaskets", "maximum compression, right gaskets")
    _finish_pair(
        fig,
        axs,
        titles,
        "γ_G = gasket position / L_la",
        "maximum compression [mm]",
        out / "fig12_max_compression.png",
    )
    return fig


SUB = (
    ["x_s", "y_s", "eta2", "xd_s", "yd_s", "w2"],
    ["x_s [m]", "y_s [mm]", "η2 [deg]", "ẋ_s [m/s]", "ẏ_s [mm/s]", "η̇2 [deg/s]"],
    [1, 1e3, np.degrees(1), 1, 1e3, np.degrees(1)],
)
UUV = (
    ["x_u", "y_u", "eta1", "xd_u", "yd_u", "w1"],
    ["x_u [m]", "y_u [m]", "η1 [deg]", "ẋ_u [m/s]", "ẏ_u [m/s]", "η̇1 [deg/s]"],
    [1, 1, np.degrees(1), 1, 1, np.degrees(1)],
)
LATERAL = (
    ["y_s", "eta2", "yd_s", "w2"],
    ["y_s [mm]", "η2 [deg]", "ẏ_s [mm/s]", "η̇2 [deg/s]"],
    [1e3, np.degrees(1), 1e3, np.degrees(1)],
)


def write_all(out: Path, res, params, cases):
    c1, c2 = [0, 1, 2], [3, 4, 5]
    fig8(out, res, params, cases, c1)
    forces(out, res, cases, c1, "fig09_forces.png")
    motion(
        out,
        res,
        cases,
        c1,
        *SUB[:2],
        "fig10_sub_motion.png",
        SUB[2],
        in_tube=True,
        params=params[0],
    )
    motion(out, res, cases, c1, *UUV[:2], "fig11_uuv_motion.png", UUV[2])
    fig12(out, res, params, cases, c2)
    motion(
        out,
        res,
        cases,
        c2,
        *LATERAL[:2],
        "fig13_sub_lateral.png",
        LATERAL[2],
        in_tube=True,
        params=params[3],
    )
    fig14(out, res, params, cases, c2)
