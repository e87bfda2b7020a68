# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Which parameters matter, and a design that holds across launch speeds
#
# First the sensitivity of every summary metric to every config key (MODEL.md §13): one
# forward-mode pass, reported as elasticities. Then a gasket design optimised for the
# CVaR at level 0.9 of J over launch speeds uniform in 0.5–2 m/s, against the nominal
# optimum, across the whole speed range.

# %%
import json
import os
import tempfile
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np

jax.config.update("jax_enable_x64", True)
from sepjax import xla_cpu; xla_cpu.configure()  # before the first computation (README, Speed)
SMALL = os.environ.get("SEPJAX_NOTEBOOK_SMALL") == "1"
# The shortened case: 0.05 s of steady sailing, exit near 0.56 s, RK4 step 0.25 ms.
SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"] if SMALL else []

# %%
from sepjax.commands import sensitivity
from sepjax.config import Config

cfg = Config.load(None, SHORT)
sens = sensitivity.run(cfg)
print(f"{len(sens.record['parameters'])} keys, {len(sens.record['metrics'])} metrics, "
      f"{sens.record['seconds']:.1f} s (compile included)")

fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for ax, m in zip(axes, ["pitch_sub_deg", "peak_load_N"]):
    top = sensitivity.top(sens, m, 10)
    v = np.array([e for _, e in top])
    ax.barh(range(len(top)), v, color=np.where(v >= 0, "tab:red", "tab:blue"))
    ax.set_yticks(range(len(top)), [k for k, _ in top], fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0, color="k", lw=0.8)
    ax.set_title(f"{sens.record['metrics'][m]['label']}: elasticities", fontsize=10)
fig.tight_layout()
for m in ["pitch_sub_deg", "peak_load_N"]:
    k, e = sensitivity.top(sens, m, 1)[0]
    print(f"{m}: the largest elasticity is {k} ({e:+.3g})")

# %% [markdown]
# The robust design: `python -m optimize --robust cvar:0.9` on a config whose
# `[uncertainty]` table makes the launch speed uniform in 0.5–2 m/s.

# %%
from optimize.cli import main

work = Path(tempfile.mkdtemp())
(work / "case.toml").write_text(
    '[uncertainty]\nseed = 0\nsamples = 8\n"uuv.speed" = "uniform:0.5:2.0"\n'
)
sizes = (["--steps", "2", "--robust-steps", "2", "--screen", "0", "--fresh-samples", "16"]
         if SMALL else [])
args = [str(work / "case.toml"), *sum((["--set", s] for s in SHORT), []), "--weight", "0.5",
        "--robust", "cvar:0.9", "--out", str(work / "run"), *sizes]
assert main(args) == 0
r = json.loads((work / "run" / "result.json").read_text())
ev = r["evaluation"]
for who in ("robust_design", "nominal_optimum"):
    j = ev[who]["objective"]
    print(f"{who}: hard-mode J on {ev['samples']} fresh conditions: mean {j['mean']:.4f}, "
          f"p90 {j['p90']:.4f}, max {j['max']:.4f}")
print(f"p90 margin of the robust design: {ev['p90_J_margin']:.4f}")

# %% [markdown]
# Both designs across the envelope: pitch and load against launch speed, hard mode,
# full run (the block the fresh evaluation compiled).

# %%
from optimize import loop, robust
from sepjax.case import prepare

base, _ = prepare(Config.load(work / "case.toml", SHORT))
setup, _ = loop.prepare(base, [0.5])
block = r["robust"]["samples"]  # the blocks the run compiled
speeds = np.linspace(0.5, 2.0, block * (1 if SMALL else 3))
grid = robust.given(Config.load(work / "case.toml", SHORT), base, {"uuv.speed": speeds}, block)
pair = np.array([[d["stiffness"], d["count"], d["spacing"]]
                 for d in (r["design"], r["nominal_optimum"]["design"])], float)
t = robust.full_run_block(setup, pair, grid, block)

fig, axes = plt.subplots(1, 2, figsize=(11, 4))
for i, label in enumerate(["robust (CVaR 0.9)", "nominal optimum"]):
    axes[0].plot(speeds, np.degrees(np.asarray(t.metrics.pitch_sub)[i]), "o-", label=label)
    axes[1].plot(speeds, np.asarray(t.metrics.peak_load)[i] / 1e3, "o-", label=label)
axes[0].set(xlabel="launch speed U0 [m/s]", ylabel="sub-vehicle peak pitch [deg]")
axes[1].set(xlabel="launch speed U0 [m/s]", ylabel="peak gasket load [kN]")
for ax in axes:
    ax.grid(alpha=0.3)
    ax.legend()
fig.tight_layout()
print("deg, across", len(speeds), "speeds")
