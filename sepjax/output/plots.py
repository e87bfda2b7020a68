"""Figures of one run: motion of both bodies, gasket compressions (paper Fig. 8)
and the combined gasket forces (Fig. 9). Uses matplotlib's Agg backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sepjax import kinematics as kin  # noqa: E402
from sepjax.output.files import save_figure  # noqa: E402

STAGE_LINES = {2: "lock released", 3: "exit"}
LIMIT = {"color": "tab:red", "lw": 0.9, "ls": ":"}  # a physical limit drawn on a plot
# A metric whose values span less than this fraction of their size is drawn on an
# axis of that width, with a note, so rounding-level changes do not look large.
FLAT_SPAN = 0.005


def limit_line(ax, y, label, *, above: bool = True):
    """A horizontal limit at ``y`` with its label at the right end."""
    ax.axhline(y, **LIMIT)
    ax.text(
        1.0,
        y,
        f"{label} ",
        transform=ax.get_yaxis_transform(),
        ha="right",
        va="bottom" if above else "top",
        fontsize=7,
        color="tab:red",
    )


def plain_numbers(ax):
    """Tick labels without matplotlib's offset or scientific multiplier."""
    for axis in (ax.xaxis, ax.yaxis):
        f = axis.get_major_formatter()
        if isinstance(f, matplotlib.ticker.ScalarFormatter):
            f.set_useOffset(False)
            f.set_scientific(False)


def flat_axis(ax, y) -> bool:
    """If the finite ``y`` span less than FLAT_SPAN of their size, widen the y axis to
    that span around them and say so on the plot; returns whether it did."""
    y = np.asarray(y, float)
    y = y[np.isfinite(y)]
    if y.size == 0:
        return False
    mid, size = 0.5 * (y.max() + y.min()), np.max(np.abs(y))
    if size == 0 or np.ptp(y) >= FLAT_SPAN * size:
        return False
    half = 0.5 * FLAT_SPAN * size
    ax.set_ylim(mid - half, mid + half)
    ax.text(
        0.02,
        0.04,
        f"spread {100 * np.ptp(y) / size:.2g} % (axis spans {100 * FLAT_SPAN:g} %)",
        transform=ax.transAxes,
        fontsize=7,
        color="0.35",
    )
    return True


def motion(arrays, params, path: Path):
    """Top: the UUV over the whole run. Bottom: the sub-vehicle in the tube
    (stages 1–2 only, so millimetres and tenths of a degree stay readable; after
    the exit its tube-frame coordinates run off to metres)."""
    t, q, st = arrays["t"], kin.pose(arrays["q"]), arrays["stage"]
    inside = st <= 2

    def tube(v):
        return np.where(inside, v, np.nan)

    fig, ax = plt.subplots(2, 3, figsize=(12, 6.5))
    rows = [
        ("x_u [m]", q.x_u),
        ("y_u [m]", q.y_u),
        ("η1 UUV pitch [deg]", np.degrees(q.eta1)),
        ("x_s in tube [m]", tube(q.x_s)),
        ("y_s in tube [mm]", tube(q.y_s * 1e3)),
        ("η2 sub pitch in tube [deg]", tube(np.degrees(q.eta2))),
    ]
    for a, (label, v) in zip(ax.flat, rows):
        a.plot(t, v)
        a.set_ylabel(label)
        a.set_xlabel("t [s]")
        a.grid(alpha=0.3)
        stage_lines(a, t, st)
    # The limits in the tube: its bottom and exit on x_s, the walls on y_s. The wall
    # holds the body only where the body is inside: once the centroid nears the exit,
    # y_s may pass the radial gap while the part still in the tube clears the wall.
    gap = 1e3 * float(params.tube.radius - params.sub.radius)
    limit_line(ax[1, 0], float(params.tube.length), "tube exit")
    limit_line(ax[1, 1], gap, f"wall: radial gap {gap:.3g} mm (inside the tube)")
    limit_line(ax[1, 1], -gap, "wall", above=False)
    if inside.any():
        t_in = t[inside]
        for a in ax[1]:
            a.set_xlim(t_in[0], t_in[-1])
    ax[0, 1].set_title("UUV, whole run")
    ax[1, 1].set_title("sub-vehicle in the tube, until the exit")
    fig.suptitle("Motion of the UUV (top) and the sub-vehicle (bottom)")
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def stage_lines(ax, t, st):
    """Dashed lines at the lock release and the exit (first sample of stages 2, 3), labelled."""
    for s, label in STAGE_LINES.items():
        idx = np.flatnonzero(st == s)
        if idx.size:
            ax.axvline(t[idx[0]], color="0.6", lw=0.8, ls="--")
            ax.text(
                t[idx[0]],
                0.98,
                f" {label}",
                transform=ax.get_xaxis_transform(),
                rotation=90,
                va="top",
                ha="right",
                fontsize=7,
                color="0.4",
            )


def gasket_colours(fig, axes, n: int):
    """A viridis colour per gasket 1..n (bottom first) and a colourbar on ``fig``
    beside ``axes`` naming them."""
    cmap = plt.get_cmap("viridis", n)
    norm = matplotlib.colors.BoundaryNorm(np.arange(0.5, n + 1.5), n)
    sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(sm, ax=axes, label="gasket (1 = bottom)")
    bar.set_ticks(np.unique(np.linspace(1, n, min(n, 6)).round()))
    return [cmap(i) for i in range(n)]


def compression(arrays, params, path: Path):
    stage2 = arrays["stage"] == 2
    disp = kin.part(arrays["q"], "x_s") - float(params.sub.tail_length)
    fig, ax = plt.subplots(1, 2, figsize=(12.5, 4.5), sharey=True, layout="constrained")
    n = arrays["compression_left"].shape[1]
    colours = gasket_colours(fig, ax, n)
    preload = 1e3 * float(params.gaskets.preload)
    allowable = 1e3 * float(params.natural_length)  # compressed to nothing
    for a, side in zip(ax, ("left", "right")):
        c = arrays[f"compression_{side}"] * 1e3
        for i in range(n):
            a.plot(disp[stage2], c[stage2, i], color=colours[i], lw=0.9)
        limit_line(a, preload, f"preload δ0 {preload:.3g} mm")
        limit_line(a, allowable, f"allowable: the natural length {allowable:.3g} mm", above=False)
        a.set_title(f"{side} gaskets")
        a.set_xlabel("sub-vehicle displacement in the tube γ_t [m]")
        a.grid(alpha=0.3)
    ax[0].set_ylabel("compression [mm]")
    save_figure(fig, path)
    return fig


def forces(arrays, params, path: Path):
    t = arrays["t"]
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, arrays["force_left"] / 1e3, label="left F_L")
    ax.plot(t, arrays["force_right"] / 1e3, label="right F_R")
    stage_lines(ax, t, arrays["stage"])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("combined gasket force [kN]")
    ax.legend()
    fig.tight_layout()
    save_figure(fig, path)
    return fig


def write_all(out: Path, arrays, params) -> dict:
    """Every figure of one run; returns them by file name (closed, inspectable)."""
    figs = {
        "motion.png": motion(arrays, params, out / "motion.png"),
        "compression.png": compression(arrays, params, out / "compression.png"),
        "forces.png": forces(arrays, params, out / "forces.png"),
    }
    if params.sub.cn_table is not None:
        cn_table(out / "normal_coefficient.png", params.sub.cn_table)
    return figs


def _number(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


def _show(v) -> str:
    x = _number(v)
    return str(v) if np.isnan(x) else f"{x:g}"


def _axis_label(key: str) -> str:
    from sepjax.config import KEYS

    section, name = key.split(".", 1)
    k = KEYS.get(section, {}).get(name)
    return f"{key} [{k.unit}]" if k is not None and k.unit else key


def sweep_plots(out: Path, keys, table, metric_keys):
    """One figure per swept key: every scalar metric against that key, one
    series per value of a second swept key (a grid of two), failed runs
    (status other than ok) marked with a red cross. Returns the figures."""
    from sepjax.metrics import SCALAR_LABELS

    figs = {}
    for key in keys:
        raw = [r[key] for r in table]
        x = np.array([_number(v) for v in raw])
        ticks = None
        if np.isnan(x).any():  # a text key (sim.contact): categories
            ticks = list(dict.fromkeys(raw))
            x = np.array([ticks.index(v) for v in raw], float)
        others = [k for k in keys if k != key]
        groups = {None: np.arange(len(table))}
        if len(others) == 1 and len({r[others[0]] for r in table}) <= 10:
            values = list(dict.fromkeys(r[others[0]] for r in table))
            groups = {
                v: np.array([i for i, r in enumerate(table) if r[others[0]] == v]) for v in values
            }
        bad = np.array([r["status"] != "ok" for r in table])
        rows = -(-len(metric_keys) // 4)  # every metric a panel, four to a row
        fig, axs = plt.subplots(rows, 4, figsize=(15, 3.25 * rows), sharex=True, squeeze=False)
        for ax in axs.flat[len(metric_keys) :]:
            ax.set_visible(False)
        for ax, m in zip(axs.flat, metric_keys):
            y = np.array([_number(r[m]) for r in table])
            for v, idx in groups.items():
                idx = idx[np.argsort(x[idx], kind="stable")]
                label = None if v is None else f"{others[0]} = {_show(v)}"
                ax.plot(x[idx], y[idx], ".-" if v is not None else ".", label=label, alpha=0.8)
            if bad.any():
                ax.plot(x[bad], y[bad], "x", color="red", ms=8, label="failed (strike, …)")
            name, unit = SCALAR_LABELS.get(m, (m, ""))
            ax.set_ylabel(f"{name} [{unit}]" if unit else name, fontsize=8)
            ax.grid(alpha=0.3)
            flat_axis(ax, y)
            plain_numbers(ax)
        for ax in axs.flat[max(len(metric_keys) - 4, 0) : len(metric_keys)]:  # each column's lowest
            ax.xaxis.set_tick_params(labelbottom=True)
            ax.set_xlabel(_axis_label(key))
            if ticks is not None:
                ax.set_xticks(range(len(ticks)), ticks)
            elif np.all(x == np.round(x)) and np.ptp(x) < 1e3:
                ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
            elif np.all(x > 0) and (x.max() >= 20 * x.min() or "stiffness" in key):
                ax.set_xscale("log")  # stiffness spans decades of catalogue grades
                values = np.unique(x[np.isfinite(x)])
                if len(values) <= 8:  # the swept values themselves as the ticks
                    ax.xaxis.set_major_locator(matplotlib.ticker.FixedLocator(values))
                    ax.xaxis.set_major_formatter(
                        matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:.3g}")
                    )
                    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            plain_numbers(ax)
        handles, labels = axs.flat[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, loc="upper center", ncol=min(len(handles), 6), fontsize=8)
        fig.tight_layout(rect=(0, 0, 1, 0.94 if handles else 1))
        save_figure(fig, out / f"sweep_{key.replace('.', '_')}.png")
        figs[key] = fig
    return figs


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


def tornado(path: Path, items, metric: dict, derived=()):
    """Tornado chart of one metric: ``items`` [(key label, elasticity)] of the keys a
    user sets, largest first; ``derived`` (the same for derived defaults) in a panel
    of its own below, since those keys move with the ones they derive from."""
    panels = [(items, "keys you set")] + ([(derived, "derived keys")] if derived else [])
    heights = [max(len(p), 1) for p, _ in panels]
    fig, axes = plt.subplots(
        len(panels),
        1,
        squeeze=False,
        height_ratios=heights,
        figsize=(8, 0.45 * sum(heights) + 1.9 + 0.6 * (len(panels) - 1)),
    )
    for ax, (rows, what) in zip(axes[:, 0], panels):
        y = np.arange(len(rows))
        v = np.array([e for _, e in rows], dtype=float)
        ax.barh(y, v, color=np.where(v >= 0, "tab:red", "tab:blue"))
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(y, [k for k, _ in rows], fontsize=8)
        ax.invert_yaxis()
        ax.set_ylabel(what, fontsize=8)
        ax.grid(alpha=0.3, axis="x")
    axes[-1, 0].set_xlabel("elasticity ∂ln m/∂ln p (per unit of p where marked)")
    value = "n/a" if metric["value"] is None else f"{metric['value']:.4g} {metric['unit']}"
    hard = metric.get("hard_value")
    hard = "" if hard is None else f"; hard contact {hard:.4g} {metric['unit']}"
    fig.suptitle(
        f"{metric['label']}\n(smooth contact {value}{hard}): the {len(items)} largest", fontsize=10
    )
    fig.tight_layout()
    save_figure(fig, path)
