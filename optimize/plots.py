"""Figures of an optimisation: J against step, the design's path, the Pareto front."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sepjax.output.files import save_figure


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def history_plots(out: Path, history, hard: list | None = None, final: dict | None = None):
    """objective.png (smooth J, P/P₀, F/F₀ against step, with ``hard``: (step,
    hard-mode J, label) marks of integer designs) and design.png (k_e, n, Δl
    against step, with ``final``, the returned design's {stiffness, count,
    spacing}, marked at the last step). Returns the two figures (None without a
    history)."""
    import matplotlib.ticker

    plt = _plt()
    h = np.array([r[1:] for r in history if r[0] == 0], dtype=float)
    if len(h) == 0:
        return None
    step = h[:, 0]
    fig, ax = plt.subplots(figsize=(6.5, 5.2))
    ax.plot(step, h[:, 1], label="J (smooth)")
    ax.plot(step, h[:, 2], "--", label="pitch term P/P₀")
    ax.plot(step, h[:, 3], ":", label="load term F/F₀")
    for (s, j, label), marker in zip(hard or [], "oD^*"):
        ax.plot(
            s,
            j,
            marker,
            ms=12 if marker == "*" else 7,
            color="k",
            mfc="none" if marker != "*" else "k",
            label=f"{label}, hard mode: J = {j:.4g}",
        )
    ax.set_xlabel("step")
    ax.set_ylabel("objective (at the integer count)")
    # below the axes: inside, the legend covered the load term's curve
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, out / "objective.png")

    fig_j = fig
    fig, axs = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    names = ("stiffness", "count", "spacing")
    for ax, col, label, name in zip(axs, (4, 5, 6), ("k_e [N/m]", "n (held)", "Δl [m]"), names):
        ax.plot(step, h[:, col], ".-", label="Adam (smooth)")
        if final is not None:
            ax.plot(
                step[-1],
                final[name],
                "*",
                ms=12,
                color="k",
                label=f"returned design: {final[name]:.4g}",
            )
            ax.legend(fontsize=7, loc="best")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    n = h[:, 5]
    if np.ptp(n) == 0:  # a held count: one integer, not a magnified ±0.1 axis
        axs[1].set_ylim(n[0] - 1.5, n[0] + 1.5)
    axs[1].yaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    axs[0].set_yscale("log")
    axs[-1].set_xlabel("step")
    fig.tight_layout()
    save_figure(fig, out / "design.png")
    return fig_j, fig


def pareto_plot(out: Path, rows: list[dict], paper: list[dict]) -> None:
    """pareto.png: peak pitch against peak load for each weight, the paper's cases marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4.5))
    load = [r["peak_load_N"] / 1e3 for r in rows]
    pitch = [r["pitch_sub_deg"] for r in rows]
    ax.plot(load, pitch, "o-", label="optimised (hard mode)")
    for r, x, y in zip(rows, load, pitch):
        ax.annotate(
            f"w={r['weight']:.2f}", (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points"
        )
    for p in paper:
        ax.plot(p["peak_load_N"] / 1e3, p["pitch_sub_deg"], "s", label=p["label"])
    ax.set_xlabel("peak gasket load max(F_L, F_R) [kN]")
    ax.set_ylabel("sub-vehicle peak pitch [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "pareto.png")


def layout_figure(path: Path, r):
    """layout.png: each gasket's stiffness against its height in the tube, left and right
    walls, graded against the best uniform layout (log stiffness axis), and the hard
    J of every iterate. ``r`` is a ``graded.Result``."""
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.2), layout="constrained")
    for ax, side in zip(axs[:2], ("left", "right")):
        shown = (
            ("best uniform", r.uniform, "s--"),
            ("graded", r.graded, "o-"),
            ("catalogue", r.rounded, "x:"),
        )
        for name, c, style in shown:
            if c is None:
                continue
            ax.plot(
                c.layout["positions"],
                c.layout[f"stiffness_{side}"],
                style,
                ms=4,
                label=f"{name}: J = {c.objective:.4g}",
            )
        ax.set_yscale("log")
        ax.set_xlabel("gasket height above the tube bottom [m]")
        ax.set_ylabel("stiffness k [N/m]")
        ax.set_title(f"{side} wall")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    steps = [h["step"] for h in r.history]
    hard = [h["hard_objective"] for h in r.history]
    ok = [h["hard_feasible"] for h in r.history]
    axs[2].plot(steps, hard, "-", lw=0.8, color="0.5", label="hard J of each iterate")
    axs[2].plot(
        [s for s, o in zip(steps, ok) if o],
        [h for h, o in zip(hard, ok) if o],
        "o",
        ms=3,
        label="feasible in hard contact",
    )
    axs[2].axhline(r.uniform.objective, ls="--", color="k", lw=0.8, label="best uniform")
    axs[2].set_xlabel("Adam step")
    axs[2].set_ylabel("hard-mode J")
    axs[2].grid(alpha=0.3)
    axs[2].legend(fontsize=8)
    save_figure(fig, path)
    return fig


def envelope_figure(path: Path, r):
    """envelopes.png: each gasket's largest compression [mm] and its peak force
    k_i · δ_max,i [kN] (hard contact, full run) against its height, left and right
    walls, for the best uniform, the graded and (with a catalogue) the catalogue
    layout. ``r`` is a ``graded.Result``."""
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True, layout="constrained")
    shown = (
        ("best uniform", r.uniform, "s--"),
        ("graded", r.graded, "o-"),
        ("catalogue", r.rounded, "x:"),
    )
    for col, side in enumerate(("left", "right")):
        for name, c, style in shown:
            if c is None:
                continue
            x = np.asarray(c.layout["positions"])
            comp = np.asarray(c.metrics[f"max_compression_{side}_mm"])
            k = np.asarray(c.layout[f"stiffness_{side}"])
            axs[0, col].plot(x, comp, style, ms=4, label=name)
            axs[1, col].plot(x, k * comp / 1e6, style, ms=4, label=name)  # N/m · mm → kN
        axs[0, col].set(title=f"{side} wall", ylabel="largest compression [mm]")
        axs[1, col].set(
            xlabel="gasket height above the tube bottom [m]", ylabel="peak gasket force k·δ [kN]"
        )
        for ax in axs[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    save_figure(fig, path)
    return fig


def launch_figure(path: Path, base, shaped):
    """launch.png: the thrust history beside the sub-vehicle's acceleration along the
    tube, its pitch in the tube and the combined wall load, for the config's launch
    (``base``, a Params) and the shaped one (``shaped``), hard contact, full run."""
    from sepjax.integrate import simulate
    from sepjax.kinematics import pose, rates
    from sepjax.params import with_contact

    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(11, 7), sharex=True, layout="constrained")
    end = 0.0
    for name, p, style in (("config's launch", base, "--"), ("shaped launch", shaped, "-")):
        tr = simulate(with_contact(p, "hard")).trajectory
        t, y = np.asarray(tr.t), np.asarray(tr.y)
        end = max(end, float(np.max(t[np.asarray(tr.stage) < 3], initial=t[-1])))
        t0 = float(p.launch.time)
        s = np.linspace(0.0, float(p.launch.push), 400)
        f = np.broadcast_to(np.asarray(p.launch.thrust_at(s)), s.shape)
        axs[0, 0].plot(
            np.concatenate([[t0 - 0.02, t0], t0 + s, [t0 + s[-1], t0 + s[-1] + 0.05]]),
            np.concatenate([[0, 0], f, [0, 0]]) / 1e3,
            style,
            label=name,
        )
        xd = np.asarray(rates(y[:, 6:]).xd_s)
        axs[0, 1].plot(t, np.gradient(xd, t) / 9.81, style, label=name)
        axs[1, 0].plot(t, np.degrees(np.asarray(pose(y[:, :6]).eta2)), style, label=name)
        load = np.maximum(np.asarray(tr.force_left), np.asarray(tr.force_right))
        axs[1, 1].plot(t, load / 1e3, style, label=name)
    axs[0, 0].set(ylabel="launch thrust f [kN]", title="thrust history")
    axs[0, 1].set(ylabel="sub-vehicle acceleration along the tube [g]", title="acceleration")
    axs[1, 0].set(xlabel="t [s]", ylabel="η2, sub-vehicle pitch in the tube [deg]")
    axs[1, 1].set(xlabel="t [s]", ylabel="combined wall load, larger wall [kN]")
    for ax in axs.flat:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_xlim(float(base.launch.time) - 0.05, end + 0.05)  # to the tail's exit
    save_figure(fig, path)
    return fig
