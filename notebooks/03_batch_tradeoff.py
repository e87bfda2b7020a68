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
# # Batch sweeps and the pitch-versus-load trade-off
#
# A grid of stiffness × count in one vmapped, chunked batch: every design's peak pitch against its peak load.

# %%
import os
import jax
import numpy as np
import matplotlib.pyplot as plt

jax.config.update("jax_enable_x64", True)
from sepjax import xla_cpu; xla_cpu.configure()  # before the first computation (README, Speed)
SMALL = os.environ.get("SEPJAX_NOTEBOOK_SMALL") == "1"
# The shortened case: 0.05 s of steady sailing, exit near 0.56 s, RK4 step 0.25 ms.
SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"] if SMALL else []

# %%
from sepjax import batch
from sepjax.commands import sweep
from sepjax import metrics as mx
from sepjax.config import Config

cfg = Config.load(None, SHORT + ['sim.contact="hard"'])
ks = [5e4, 3e5, 1e6, 3e6] if SMALL else list(np.geomspace(5e4, 5e6, 9))
ns = [10, 20, 30] if SMALL else [6, 10, 15, 20, 30, 40]
points = sweep.grid_points([('gaskets.stiffness', ks), ('gaskets.count', ns)])
params = sweep.build(cfg, points)
res = batch.evaluate(batch.stack(params), chunk=16)
status = np.array([mx.STATUS[s] for s in res.status])
print(len(points), 'runs;', int(res.ok.sum()), 'valid separations;',
      {str(s): int((status == s).sum()) for s in set(status) if s != 'ok'} or 'no failures')

# %% [markdown]
# A design whose body reaches the tube wall (status `strike`) is a failed separation, whatever
# its pitch and load: it is marked with a red cross and left out of the front below.

# %%
pitch = np.degrees(res.metrics.pitch_sub)
load = res.metrics.peak_load / 1e3
k = np.array([p['gaskets.stiffness'] for p in points])
ok = res.ok
sc = plt.scatter(load[ok], pitch[ok], c=np.log10(k[ok]))
plt.scatter(load[~ok], pitch[~ok], marker='x', color='red', label='strike (failed separation)')
plt.colorbar(sc, label='log10 k_e [N/m]')
plt.xlabel('peak load [kN]'); plt.ylabel('peak pitch [deg]'); plt.grid(alpha=0.3)
plt.legend()

# %% [markdown]
# The non-dominated valid designs: no other valid design has both less pitch and less load.

# %%
valid = np.flatnonzero(ok)
front = [i for i in valid if not any(
    (pitch[j] <= pitch[i]) & (load[j] <= load[i]) & ((pitch[j] < pitch[i]) | (load[j] < load[i]))
    for j in valid)]
for i in sorted(front, key=lambda i: load[i]):
    print(points[i], f'{pitch[i]:.3f} deg, {load[i]:.1f} kN')
