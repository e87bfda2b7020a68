"""Can one parameter set of a box show both of Table 3's wall patterns?

    python calibration/orderings.py [TARGETS.toml] [--points N] [--seed S]

Screens the free parameters' box of a targets file (default
calibration/paper.toml, the plausible ranges of MODEL.md §12) with N Sobol
points, in hard contact on the file's ``search`` case, at n = 20 and
k_e = 2.5e5 N/m (the Table 3 row the calibration fits). For each point it
checks the left wall's pattern (bottom mean ≤ 0.6 mm, and bottom < middle < top) and the
right wall's (middle the largest), and prints how many points meet each, how
many meet both, and where in the box each kind lies (mean unit coordinate
of every free key, 0 = its low bound, 1 = its high bound).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from scipy.stats import qmc  # noqa: E402

from sepjax.commands import calibrate as cal  # noqa: E402
from sepjax.config import Config  # noqa: E402

HERE = Path(__file__).resolve().parent
CASE = {"gaskets.count": 20, "gaskets.stiffness": 2.5e5}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("targets", nargs="?", default=str(HERE / "paper.toml"))
    ap.add_argument("--points", type=int, default=1024, help="Sobol points (a power of 2)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    spec = cal.load(args.targets)
    if CASE not in [dict(c) for c in spec.cases]:
        raise SystemExit(f"{args.targets}: needs a target or constraint on the case {CASE}")
    case = [dict(c) for c in spec.cases].index(CASE)
    prob = cal.Problem(Config.load(None, []), spec, search=True, contact="hard")
    us = qmc.Sobol(len(spec.free), scramble=True, seed=args.seed).random(args.points)
    block = 16
    rows = [
        np.asarray(prob.batch_values(jax.numpy.asarray(us[i : i + block])))
        for i in range(0, len(us), block)
    ]
    values = np.concatenate(rows)[:, case]  # (points, METRICS)
    col = {k: j for j, k in enumerate(cal.METRICS)}
    left = [values[:, col[f"table3.left.{r}_mm"]] for r in ("bottom", "middle", "top")]
    right = [values[:, col[f"table3.right.{r}_mm"]] for r in ("bottom", "middle", "top")]
    left_ok = (left[0] <= 0.6) & (left[0] < left[1]) & (left[1] < left[2])
    right_ok = (right[1] > right[0]) & (right[1] > right[2])

    print(f"{args.points} points of {args.targets}'s box, hard contact, its search case, {CASE}")
    print(f"  left pattern (bottom <= 0.6 mm, bottom < middle < top): {left_ok.sum()}")
    print(f"  right pattern (middle the largest):             {right_ok.sum()}")
    print(f"  both:                                           {(left_ok & right_ok).sum()}")
    if right_ok.any():
        print(
            f"  lowest left-bottom mean among the right-pattern points: "
            f"{left[0][right_ok].min():.3f} mm"
        )
    print("  mean unit coordinate (0 = low bound, 1 = high bound):")
    print(f"    {'key':24s} {'left pattern':>13s} {'right pattern':>14s}")
    for j, f in enumerate(spec.free):
        a = us[left_ok, j].mean() if left_ok.any() else np.nan
        b = us[right_ok, j].mean() if right_ok.any() else np.nan
        print(f"    {f.key:24s} {a:13.2f} {b:14.2f}")


if __name__ == "__main__":
    main()
