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
# # Reproducing Chen et al. (2025), §4.2 and §4.3
#
# Case 1 varies the gasket stiffness at n = 20; Case 2 keeps n·k_e = 5e6 N/m and varies the count. `sepjax reproduce` runs all six in one hard-mode batch and checks each of the paper's findings; here we run it and look at the results.

# %%
import jax
import numpy as np
import matplotlib.pyplot as plt

jax.config.update("jax_enable_x64", True)
from sepjax import xla_cpu; xla_cpu.configure()  # before the first computation (README, Speed)

# %%
from sepjax.commands import reproduce
from sepjax.config import Config

# The paper case in full (six runs in one batch; the tests run it at this size too).
r = reproduce.run(Config.load(None), progress=False)  # reproduce.write(folder, r): its files
for f in r.findings:
    print(f"{f['verdict']:>13s}  {f['claim']}")

# %% [markdown]
# ## Table 3: mean maximum compression by region
#
# The paper's values are in `reproduce.PAPER_TABLE3`.

# %%
for row in r.table3:
    paper = reproduce.PAPER_TABLE3[row['side']][row['count']]
    here = (row['bottom_mm'], row['middle_mm'], row['top_mm'])
    print(row['side'], row['count'], np.round(here, 2), 'paper', paper)

# %% [markdown]
# ## Peak pitch and load against stiffness (Case 1)

# %%
s = r.summaries[:3]
k = [c[2] for c in reproduce.CASES[:3]]
fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
ax[0].semilogx(k, [x['pitch_sub_deg'] for x in s], 'o-'); ax[0].set_ylabel('peak pitch [deg]')
ax[1].semilogx(k, [x['peak_load_N'] / 1e3 for x in s], 'o-'); ax[1].set_ylabel('peak load [kN]')
for a in ax: a.set_xlabel('k_e [N/m]'); a.grid(alpha=0.3)
plt.tight_layout()
