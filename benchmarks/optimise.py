"""Time to a design: sepjax's optimiser against a dense hard-mode grid search.

    python benchmarks/optimise.py [--weights 0.1 0.5 0.9] [--json FILE] [--quick]

On the default case, in one process and one run:

* the optimiser as a user runs it, ``python -m optimize --weight W --no-plots``
  in a fresh process per weight (start-up and compilation included): its wall
  time and final hard-mode J, first with an empty compilation cache, then
  again with its programs cached (``SEPJAX_CACHE_DIR``);
* a dense hard-mode grid over the same bounds (every integer count × 9
  log-spaced k_e × 5 spacing fractions of each count's range) through
  ``sepjax.batch.evaluate``, sharded over one XLA host device per core: its
  wall time (compile included) and its best valid J at each weight. One grid
  serves every weight. It runs full length, then stopped where the
  optimiser's search stops (the baseline's exit plus ``loop.SEARCH_MARGIN``),
  and that once more with its program already compiled;
* the same grid through the numba peer (``benchmarks/peers/numba_model.py``,
  full length, one core, first-call compile excluded). The peer computes no
  metrics, so its time is a lower bound for a numba grid search.

J is ``objective.combine`` of the hard-mode soft maxima normalised by the
config's own design, exactly as the optimiser scores its final design
(MODEL.md §9). ``--quick`` runs a coarse grid (every fourth count, 3 × 3).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
if "--xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "")
        + f" --xla_force_host_platform_device_count={os.cpu_count()}"
    )

import jax  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

from optimize import design as dz  # noqa: E402
from optimize import loop  # noqa: E402
from optimize import objective as ob  # noqa: E402
from sepjax import batch  # noqa: E402
from sepjax import metrics as mx  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import initial_state  # noqa: E402


def grid_designs(bounds: dz.Bounds, quick: bool) -> np.ndarray:
    """(m, 3) designs (k_e, n, Δl): integer counts × log-spaced k_e × spacing fractions."""
    counts = np.arange(np.ceil(bounds.count_min), np.floor(bounds.count_max) + 1)
    nk, nf = (3, 3) if quick else (9, 5)
    if quick:
        counts = counts[::4]
    k = np.geomspace(bounds.stiffness_min, bounds.stiffness_max, nk)
    f = np.linspace(0.0, 1.0, nf)
    kk, nn, ff = (a.ravel() for a in np.meshgrid(k, counts, f, indexing="ij"))
    ss = bounds.spacing_min + ff * (bounds.spacing_max(nn) - bounds.spacing_min)
    return np.stack([kk, nn, ss], axis=1)


def grid_search(hard, designs, obj: ob.Objective, weights):
    """(seconds, {weight: (best J, design)}) of a sepjax.batch grid in hard mode."""
    t0 = time.perf_counter()
    points = [dz.apply(hard, dz.Design(*d)) for d in designs]
    res = batch.evaluate(batch.stack(points), chunk=64, temperature=obj.temperature)
    m = res.metrics
    pitch, load = m.soft_pitch / obj.pitch_ref, m.soft_load / obj.load_ref
    d = dz.Design(*designs.T)
    pen = np.asarray(ob.penalty(m, d, hard))
    seconds = time.perf_counter() - t0
    best = {}
    for w in weights:
        j = np.where(res.status == mx.OK, ob.combine(w, pitch, load, pen), np.inf)
        i = int(np.argmin(j))
        best[w] = (float(j[i]), [float(v) for v in designs[i]])
    return seconds, best, int(np.sum(res.status != mx.OK))


def numba_grid(hard, designs) -> float:
    """Seconds for the numba peer to roll out every design (full length, one core)."""
    from benchmarks.peers import numba_model as nm

    smooth = ob.with_mode(hard, "smooth")
    dt = float(hard.sim.dt)
    la = hard.launch
    k0, k1 = round(float(la.time) / dt), round(float(la.time + la.duration) / dt)
    y0 = np.asarray(initial_state(smooth))
    nm.rollout(y0, dt, 10, k0, k1, 10, *nm.pack(smooth))  # compile (cached on disk)
    t0 = time.perf_counter()
    for d in designs:
        p = dz.apply(smooth, dz.Design(*d))
        nm.rollout(y0, dt, hard.sim.n_steps, k0, k1, hard.sim.save_every, *nm.pack(p))
    return time.perf_counter() - t0


def optimiser(weight: float, cache: Path) -> tuple[float, float, dict]:
    """(wall seconds, final hard J, design) of ``python -m optimize`` in a fresh
    process with its compilation cache in ``cache``."""
    env = os.environ | {"SEPJAX_CACHE_DIR": str(cache)}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "optimize",
                "--weight",
                str(weight),
                "--out",
                str(out),
                "--no-plots",
            ],
            check=True,
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        seconds = time.perf_counter() - t0
        r = json.loads((out / "result.json").read_text())
    return seconds, r["objective"], r["design"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--weights", type=float, nargs="+", default=[0.1, 0.5, 0.9])
    ap.add_argument("--quick", action="store_true", help="a coarse grid (for a smoke run)")
    ap.add_argument("--json", type=Path, help="write the results here")
    a = ap.parse_args()
    base, _ = prepare(Config.load(None))
    setup, _ = loop.prepare(base, [0.5])
    obj = jax.tree_util.tree_map(lambda v: float(np.asarray(v)[0]), setup.obj_hard)
    designs = grid_designs(setup.bounds, a.quick)
    res = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}",
        "jax": jax.__version__,
        "devices": jax.device_count(),
        "grid_points": len(designs),
        "search_steps": int(setup.search.sim.n_steps),
        "full_steps": int(setup.hard.sim.n_steps),
    }
    print(
        f"grid: {len(designs)} designs; search {res['search_steps']} of "
        f"{res['full_steps']} steps; {jax.device_count()} host devices"
    )
    runs = (
        ("grid_full", setup.hard),
        ("grid_search_length", setup.search),
        ("grid_search_length_compiled", setup.search),
    )  # the last reuses the program
    for name, p in runs:
        s, best, failed = grid_search(p, designs, obj, a.weights)
        res[name] = {
            "seconds": s,
            "failed": failed,
            "best": {str(w): {"J": j, "design": d} for w, (j, d) in best.items()},
        }
        print(
            f"{name}: {s:.1f} s, {failed} failed; best J "
            + ", ".join(f"w={w:g}: {j:.5f}" for w, (j, _) in best.items())
        )
    res["numba_grid_s"] = numba_grid(setup.hard, designs)
    print(f"numba grid (one core, full length): {res['numba_grid_s']:.1f} s")
    res["optimiser"] = {}
    for w in a.weights:
        with tempfile.TemporaryDirectory() as cache:
            s, j, d = optimiser(w, Path(cache))  # an empty cache: every program compiles
            warm, j2, _ = optimiser(w, Path(cache))  # the same run again, programs cached
        ref = res["grid_full"]["best"][str(w)]["J"]
        res["optimiser"][str(w)] = {
            "seconds": s,
            "seconds_cached": warm,
            "J": j,
            "design": d,
            "vs_grid": j / ref - 1,
            "same_J_cached": j2 == j,
        }
        print(
            f"optimiser w={w:g}: {s:.1f} s ({warm:.1f} s with its programs cached), hard J "
            f"{j:.5f} ({100 * (j / ref - 1):+.2f} % against the grid's best), design {d}"
        )
    if a.json:
        a.json.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
