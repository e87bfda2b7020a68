"""Write the research notebooks (without outputs) from the cell sources below.

    python tools/make_notebooks.py

Each notebook reads SEPJAX_NOTEBOOK_SMALL=1 (set by the test suite) to run a
shortened case; without it the paper's full 2 s case runs.
"""

from pathlib import Path

import nbformat

HERE = Path(__file__).resolve().parent.parent / "notebooks"

SETUP = """import os
import jax
import numpy as np
import matplotlib.pyplot as plt

jax.config.update("jax_enable_x64", True)
SMALL = os.environ.get("SEPJAX_NOTEBOOK_SMALL") == "1"
# The shortened case: 0.05 s of steady sailing, exit near 0.56 s, RK4 step 0.25 ms.
SHORT = ["sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4"] if SMALL else []"""

NOTEBOOKS = {
    "01_reproduce_paper.ipynb": [
        (
            "md",
            "# Reproducing Chen et al. (2025), §4.2 and §4.3\n\n"
            "Case 1 varies the gasket stiffness at n = 20; Case 2 keeps n·k_e = 5e6 N/m and "
            "varies the count. `sepjax reproduce` runs all six in one hard-mode batch and checks "
            "each of the paper's findings; here we run it and look at the results.",
        ),
        ("code", SETUP),
        (
            "code",
            "import tempfile\nfrom pathlib import Path\nfrom sepjax import reproduce\n"
            "from sepjax.config import Config\n\n"
            "out = Path(tempfile.mkdtemp()) / 'paper'\n"
            "r = reproduce.run(Config.load(None, SHORT), out, progress=False, plots=False)\n"
            "for f in r['findings']:\n    print(f\"{f['verdict']:>13s}  {f['claim']}\")",
        ),
        (
            "md",
            "## Table 3: mean maximum compression by region\n\nThe paper's values are in "
            "`reproduce.PAPER_TABLE3`.",
        ),
        (
            "code",
            "for row in r['table3']:\n"
            "    paper = reproduce.PAPER_TABLE3[row['side']][row['count']]\n"
            "    here = (row['bottom_mm'], row['middle_mm'], row['top_mm'])\n"
            "    print(row['side'], row['count'], np.round(here, 2), 'paper', paper)",
        ),
        ("md", "## Peak pitch and load against stiffness (Case 1)"),
        (
            "code",
            "s = r['summaries'][:3]\nk = [c[2] for c in reproduce.CASES[:3]]\n"
            "fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))\n"
            "ax[0].semilogx(k, [x['pitch_sub_deg'] for x in s], 'o-'); ax[0].set_ylabel('peak pitch [deg]')\n"
            "ax[1].semilogx(k, [x['peak_load_N'] / 1e3 for x in s], 'o-'); ax[1].set_ylabel('peak load [kN]')\n"
            "for a in ax: a.set_xlabel('k_e [N/m]'); a.grid(alpha=0.3)\nplt.tight_layout()",
        ),
    ],
    "02_gradient_design.ipynb": [
        (
            "md",
            "# Gradient-based gasket design\n\nJ = w·P/P₀ + (1 − w)·F/F₀ + penalties, with P and F "
            "smooth maxima over stage 2 (MODEL.md §9). We check the gradient against finite "
            "differences, then run a few Adam steps and round the count in hard mode.",
        ),
        ("code", SETUP),
        (
            "code",
            "import jax.numpy as jnp\nfrom sepjax import design as dz, objective as ob\n"
            "from sepjax.config import Config\n\n"
            "base, _ = Config.load(None, SHORT).params()\n"
            "smooth = ob.with_mode(base, 'smooth')\nobj = ob.baseline(base, 0.5)\n"
            "d0 = dz.of_params(smooth)\n"
            "terms, grad = ob.value_and_grad_jit(d0, smooth, obj)\n"
            "print('J =', float(terms.objective), ' dJ/dk_e =', float(grad.stiffness))",
        ),
        ("md", "## The gradient against a central difference"),
        (
            "code",
            "h = 1e-6 * float(d0.stiffness)\n"
            "J = lambda k: float(ob.evaluate(dz.Design(k, d0.count, d0.spacing), smooth, obj).objective)\n"
            "fd = (J(float(d0.stiffness) + h) - J(float(d0.stiffness) - h)) / (2 * h)\n"
            "print('forward mode', float(grad.stiffness), ' finite difference', fd)\n"
            "assert abs(fd / float(grad.stiffness) - 1) < 1e-4",
        ),
        ("md", "## A short optimisation"),
        (
            "code",
            "from optimize import loop\n\nsetup, _ = loop.prepare(base, [0.5])\n"
            "state = loop.initial_state(setup)\nsteps = 8 if SMALL else 60\n"
            "for _ in range(steps):\n    state = loop.advance(state, setup, 0.1, steps)\n"
            "h = np.array([r[1:] for r in state.history])\n"
            "plt.plot(h[:, 0], h[:, 1], 'o-'); plt.xlabel('step'); plt.ylabel('smooth J')\n"
            "designs, winners = loop.round_counts(state, setup)\n"
            "print('integer design', designs[0], ' hard-mode J', float(winners.objective[0]))",
        ),
    ],
    "03_batch_tradeoff.ipynb": [
        (
            "md",
            "# Batch sweeps and the pitch-versus-load trade-off\n\nA grid of stiffness × count "
            "in one vmapped, chunked batch: every design's peak pitch against its peak load.",
        ),
        ("code", SETUP),
        (
            "code",
            "from sepjax import batch, sweep\nfrom sepjax.config import Config\n\n"
            "cfg = Config.load(None, SHORT + ['sim.contact=\"hard\"'])\n"
            "ks = [1e5, 3e5, 1e6, 3e6] if SMALL else list(np.geomspace(5e4, 5e6, 9))\n"
            "ns = [10, 20, 30] if SMALL else [6, 10, 15, 20, 30, 40]\n"
            "points = sweep.grid_points([('gaskets.stiffness', ks), ('gaskets.count', ns)])\n"
            "params = sweep.build(cfg, points)\n"
            "res = batch.evaluate(batch.stack(params), chunk=16)\n"
            "print(len(points), 'runs;', int(res.ok.sum()), 'finite')",
        ),
        (
            "code",
            "pitch = np.degrees(res.metrics.pitch_sub)\nload = res.metrics.peak_load / 1e3\n"
            "k = np.array([p['gaskets.stiffness'] for p in points])\n"
            "sc = plt.scatter(load, pitch, c=np.log10(k))\nplt.colorbar(sc, label='log10 k_e')\n"
            "plt.xlabel('peak load [kN]'); plt.ylabel('peak pitch [deg]'); plt.grid(alpha=0.3)",
        ),
        ("md", "The non-dominated designs: no other design has both less pitch and less load."),
        (
            "code",
            "front = [i for i in range(len(points)) if not any(\n"
            "    (pitch[j] <= pitch[i]) & (load[j] <= load[i]) & ((pitch[j] < pitch[i]) | (load[j] < load[i]))\n"
            "    for j in range(len(points)))]\n"
            "for i in sorted(front, key=lambda i: load[i]):\n"
            "    print(points[i], f'{pitch[i]:.3f} deg, {load[i]:.1f} kN')",
        ),
    ],
}


def main():
    HERE.mkdir(exist_ok=True)
    for name, cells in NOTEBOOKS.items():
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        nb.cells = [nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
                    for kind, src in cells]  # fmt: skip
        nbformat.write(nb, HERE / name)


if __name__ == "__main__":
    main()
