"""Figures of one run: motion of both bodies, gasket compressions (paper Fig. 8)
and the combined gasket forces (Fig. 9). Uses matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sepjax import kinematics as kin  # noqa: E402
from sepjax.files import save_figure  # noqa: E402


def motion(arrays, params, path: Path):
    t, q = arrays["t"], kin.pose(arrays["q"])
    fig, ax = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    rows = [
        ("x_u [m]", q.x_u), ("y_u [m]", q.y_u), ("η1 UUV pitch [deg]", np.degrees(q.eta1)),
        ("x_s in tube [m]", q.x_s), ("y_s in tube [mm]", q.y_s * 1e3),
        ("η2 sub pitch in tube [deg]", np.degrees(q.eta2)),
    ]  # fmt: skip
    for a, (label, v) in zip(ax.flat, rows):
        a.plot(t, v)
        a.set_ylabel(label)
        _stages(a, arrays)
    for a in ax[1]:
        a.set_xlabel("t [s]")
    fig.suptitle("Motion of the UUV (top) and the sub-vehicle (bottom)")
    fig.tight_layout()
    save_figure(fig, path)


def _stages(ax, arrays):
    st, t = arrays["stage"], arrays["t"]
    for s in (2, 3):
        idx = np.flatnonzero(st == s)
        if idx.size:
            ax.axvline(t[idx[0]], color="0.6", lw=0.8, ls="--")


def compression(arrays, params, path: Path):
    stage2 = arrays["stage"] == 2
    disp = arrays["q"][:, 3] - float(params.sub.tail_length)
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    for a, side in zip(ax, ("left", "right")):
        c = arrays[f"compression_{side}"] * 1e3
        n = c.shape[1]
        cmap = plt.get_cmap("viridis")
        for i in range(n):
            a.plot(disp[stage2], c[stage2, i], color=cmap(i / max(n - 1, 1)), lw=0.9)
        a.set_title(f"{side} gaskets (colour: bottom → top)")
        a.set_xlabel("sub-vehicle displacement in the tube γ_t [m]")
    ax[0].set_ylabel("compression [mm]")
    fig.tight_layout()
    save_figure(fig, path)


def forces(arrays, params, path: Path):
    t = arrays["t"]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, arrays["force_left"] / 1e3, label="left F_L")
    ax.plot(t, arrays["force_right"] / 1e3, label="right F_R")
    _stages(ax, arrays)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("combined gasket force [kN]")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)


def write_all(out: Path, arrays, params):
    motion(arrays, params, out / "motion.png")
    compression(arrays, params, out / "compression.png")
    forces(arrays, params, out / "forces.png")
    if params.sub.cn_table is not None:
        cn_table(out / "normal_coefficient.png", params.sub.cn_table)


def sweep_plots(out: Path, keys, table, metric_keys):
    """One figure per swept key: every scalar metric against that key."""

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return np.nan

    for key in keys:
        x = np.array([num(r[key]) for r in table])
        fig, axs = plt.subplots(2, 4, figsize=(14, 6), sharex=True)
        for ax, m in zip(axs.flat, metric_keys):
            y = np.array([num(r[m]) for r in table])
            ax.plot(x, y, ".", alpha=0.7)
            ax.set_ylabel(m)
            ax.grid(alpha=0.3)
        for ax in axs[-1]:
            ax.set_xlabel(key)
        fig.tight_layout()
        save_figure(fig, out / f"sweep_{key.replace('.', '_')}.png")


def hydro_fit(path: Path, table, fit):
    """Data against fitted polynomials, like the paper's Fig. 4."""
    a = table["alpha_deg"]
    fine = np.linspace(a.min(), a.max(), 400)
    fig, axs = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, c in zip(axs, ("cl", "cd", "cm")):
        ax.plot(a, table[c], "o", ms=4, label="table")
        ax.plot(fine, np.polynomial.polynomial.polyval(np.radians(fine), fit[c]), label="fit")
        ax.set_xlabel("α [deg]")
        ax.set_ylabel(c.upper().replace("C", "C_", 1))
        ax.set_title(f"rms {fit['rms'][c]:.2g}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def cn_table(path: Path, table):
    """The sub-vehicle's c_n(α) table and its interpolant, like the paper's Fig. 5."""
    a = np.asarray(table.alpha)
    fine = np.linspace(a.min(), a.max(), 2000)
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.plot(np.degrees(a), np.asarray(table.cn), ".", ms=3, label="table")
    ax.plot(np.degrees(fine), np.asarray(table(fine)), lw=1, label="monotone cubic")
    ax.set_xlabel("α [deg]")
    ax.set_ylabel("c_n")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def calibration(path: Path, fit: dict):
    """Each target against its fitted value (hard and smooth), with its ±σ band."""
    targets = fit["targets"]
    labels = [
        f"{t['metric']}\n{', '.join(f'{k}={v:g}' for k, v in t['set'].items())}" for t in targets
    ]
    y = np.arange(len(targets))
    fig, ax = plt.subplots(figsize=(8, 0.5 * len(targets) + 1.8))
    value = np.array([t["value"] for t in targets])
    ref = np.where(value != 0, value, 1.0)  # a zero target is shown against 1

    def ratio(key):
        return np.array([t[key] for t in targets]) / ref

    sigma = ratio("sigma") * np.sign(ref)
    ax.barh(y, 2 * sigma, left=1 - sigma, color="0.85", label="target ± σ")
    ax.plot(ratio("hard"), y, "o", label="fit, hard contact")
    ax.plot(ratio("smooth"), y, "x", label="fit, smooth contact")
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_yticks(y, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("fitted value / target value")
    ax.set_title(f"calibration: hard-mode cost {fit['cost_hard']:.3g}", fontsize=10)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    save_figure(fig, path)
