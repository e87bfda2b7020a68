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
# # The launch thrust designed with the gaskets
#
# The paper's ejector pushes a constant 145.6 kN for 0.06 s. The launch reaction acts
# ahead of the UUV's centroid, so the shape of the push sets how hard the sub-vehicle
# is pressed onto the gaskets. Here the push is a piecewise-linear thrust history
# (MODEL.md §4.4) whose knot forces are design variables, at the paper's impulse, with
# the exit speed held at least at the constant push's. The question: how much of J
# does the shape alone buy, and does designing it together with a graded stiffness
# profile beat the graded profile alone under the same limits?

# %%
import os
import tempfile
from pathlib import Path

import jax
from IPython.display import Image, display

jax.config.update("jax_enable_x64", True)
from sepjax import xla_cpu; xla_cpu.configure()  # before the first computation (README, Speed)
SMALL = os.environ.get("SEPJAX_NOTEBOOK_SMALL") == "1"
# Small: the shortened case (RK4 step 0.25 ms), four gaskets whose positions vary, two
# knots: the push alone (2 variables) takes forward-mode gradients, the layouts (5 and 7)
# reverse mode. Full: the default case, 20 gaskets with a stiffness each per wall, seven
# knots.
SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"] if SMALL else []
COUNT, KNOTS, STEPS = (4, 2, 3) if SMALL else (20, 7, 40)
GASKETS = ["positions"] if SMALL else ["stiffness"]

# %%
from optimize import graded
from optimize.constraints import DesignTable
from sepjax.case import prepare
from sepjax.config import Config
from sepjax.integrate import simulate

base, _ = prepare(Config.load(None, [*SHORT, f"gaskets.count={COUNT}"]))
v_exit = float(simulate(base).metrics.exit_speed)
floor = {"min_exit_speed_mps": v_exit}  # a limit on every run
knots = {"launch_knots": KNOTS}  # a shaped launch's own key
print(f"the constant push: impulse {float(base.launch.impulse):.0f} N s over "
      f"{float(base.launch.duration):g} s, exit speed {v_exit:.4f} m/s")

# %% [markdown]
# First the push alone, on the config's gaskets: the same impulse and push length,
# the exit speed at least the constant push's.

# %%
alone = graded.run(base, DesignTable.read(floor | knots | {"vary": ["launch"]}), 0.5, steps=STEPS)
print(graded.report(alone))
work = Path(tempfile.mkdtemp())
graded.write(work, alone)
if (work / "launch.png").is_file():  # written where a push met every limit
    display(Image(filename=str(work / "launch.png")))

# %% [markdown]
# Then the graded layout alone (a stiffness per gasket and per wall; in the small run
# the gaskets' positions), and the layout with the push, under the same exit-speed
# floor.

# %%
stiff = graded.run(base, DesignTable.read(floor | {"vary": GASKETS}), 0.5, steps=STEPS)

# %%
joint = graded.run(
    base, DesignTable.read(floor | knots | {"vary": [*GASKETS, "launch"]}), 0.5, steps=STEPS
)
print(graded.report(joint))

# %%
for name, r in (("push alone", alone), ("graded alone", stiff), ("graded + push", joint)):
    c = r.graded
    if c is None:
        print(f"{name:14s}: no design met the exit-speed floor in hard contact")
        continue
    m = c.metrics
    print(f"{name:14s}: hard-mode J {c.objective:.4f}, pitch {m['pitch_sub_deg']:.3f} deg, "
          f"combined load {m['peak_load_N'] / 1e3:.2f} kN, exit speed "
          f"{m['exit_speed_mps']:.4f} m/s")
if joint.graded is not None and stiff.graded is not None:
    print(f"graded + push over graded alone: {joint.graded.objective / stiff.graded.objective:.3f}")
