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
# # A graded gasket layout under an engineer's limits, from a catalogue
#
# One stiffness per gasket and per wall (MODEL.md §8), designed by reverse-mode
# gradients of J through the smooth rollout and scored in hard contact, under a
# `[design]` table: a clearance margin the body must keep to the wall, and a
# catalogue of gasket grades the layout must be built from. The question: how much
# better than the best uniform stiffness is the graded layout, what does it cost the
# single gaskets, and what does rounding to the catalogue lose?

# %%
import os
import tempfile
from pathlib import Path

import jax
from IPython.display import Image, display

jax.config.update("jax_enable_x64", True)
from sepjax import xla_cpu; xla_cpu.configure()  # before the first computation (README, Speed)
SMALL = os.environ.get("SEPJAX_NOTEBOOK_SMALL") == "1"
# The shortened case: 0.05 s of steady sailing, exit near 0.56 s, RK4 step 0.25 ms.
SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"] if SMALL else []
STEPS = 3 if SMALL else 40
GRADES = [5e4, 1e5, 2e5, 5e5, 1e6, 2e6, 5e6]  # a catalogue [N/m]

# %% [markdown]
# The design table. `vary = ["stiffness"]` keeps the config's 20 positions; the
# clearance limit asks for 14 mm of the 20 mm radial gap.

# %%
from optimize import graded
from optimize.constraints import DesignTable
from sepjax.case import prepare
from sepjax.config import Config

table = DesignTable.read({"vary": ["stiffness"], "min_clearance_mm": 14.0,
                          "stiffness_grades": GRADES})
base, _ = prepare(Config.load(None, SHORT))
r = graded.run(base, table, 0.5, steps=STEPS)
print(graded.report(r))

# %% [markdown]
# Where the stiffness goes, and what the gaskets carry: `layout.png` and
# `envelopes.png`, the figures `python -m optimize --layout graded` writes.

# %%
work = Path(tempfile.mkdtemp())
graded.write(work, r)
display(Image(filename=str(work / "layout.png")))
display(Image(filename=str(work / "envelopes.png")))

# %%
u, g, c = r.uniform, r.graded, r.rounded
for name, cand in (("best uniform", u), ("graded", g), ("catalogue", c)):
    m = cand.metrics
    print(f"{name:12s}: hard-mode J {cand.objective:.4f}, pitch {m['pitch_sub_deg']:.3f} deg, "
          f"combined load {m['peak_load_N'] / 1e3:.2f} kN, single gasket "
          f"{m['peak_gasket_force_N'] / 1e3:.2f} kN, clearance {m['min_clearance_mm']:.2f} mm")
print(f"graded over best uniform: {g.objective / u.objective:.3f}; "
      f"the catalogue over graded: {c.objective / g.objective:.3f}")
