"""Figures of an optimisation: J against step, the design's path, the Pareto front."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sepjax.files import save_figure


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def history_plots(out: Path, history, hard: list | None = None):
    """objective.png (smooth J, P/P₀, F/F₀ against step, with ``hard``: (step,
    hard-mode J, label) marks of integer designs) and design.png (k_e, n, Δl
    against step). Returns the two figures (None without a history)."""
    plt = _plt()
    h = np.array([r[1:] for r in history if r[0] == 0], dtype=float)
    if len(h) == 0:
        return None
    step = h[:, 0]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(step, h[:, 1], label="J (smooth)")
    ax.plot(step, h[:, 2], "--", label="pitch term P/P₀")
    ax.plot(step, h[:, 3], ":", label="load term F/F₀")
    for (s, j, label), marker in zip(hard or [], "oD^*"):
        ax.plot(s, j, marker, ms=12 if marker == "*" else 7, color="k", mfc="none"
                if marker != "*" else "k", label=f"{label}, hard mode: J = {j:.4g}")  # fmt: skip
    ax.set_xlabel("step")
    ax.set_ylabel("objective (at the integer count)")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, out / "objective.png")

    fig_j = fig
    fig, axs = plt.subplots(3, 1, figsize=(6, 6), sharex=True)
    for ax, col, label in zip(axs, (4, 5, 6), ("k_e [N/m]", "n (held)", "Δl [m]")):
        ax.plot(step, h[:, col], ".-")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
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
        ax.annotate(f"w={r['weight']:.2f}", (x, y), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")  # fmt: skip
    for p in paper:
        ax.plot(p["peak_load_N"] / 1e3, p["pitch_sub_deg"], "s", label=p["label"])
    ax.set_xlabel("peak gasket load max(F_L, F_R) [kN]")
    ax.set_ylabel("sub-vehicle peak pitch [deg]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "pareto.png")
