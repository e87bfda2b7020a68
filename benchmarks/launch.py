"""Exit speed and hard-mode J against the length of a push of fixed impulse.

    python benchmarks/launch.py [--json FILE]

Flat pushes of the default case's impulse (f t_h = 8 736 N s) over 0.03–0.14 s,
then the longer pushes with a little more impulse, each scored in hard contact
on the full run with J normalised by the default case (MODEL.md §9, w = 0.5).
The table behind benchmarks/RESULTS.md's "Shaped launch profiles".
"""

from __future__ import annotations

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from optimize import graded  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402
from sepjax.integrate import rollout  # noqa: E402

PUSHES = (0.03, 0.045, 0.06, 0.08, 0.10, 0.14)  # s, at the default impulse
MORE = ((0.10, 1.0095), (0.14, 1.0195))  # s and the impulse over the default's


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the rows here")
    a = ap.parse_args(argv)
    base = prepare(Config.load(None))[0]
    goal = graded.goal_for(base, 0.5, 0.0, 0.01, "hard")
    metrics = jax.jit(lambda p: rollout(p, temperature=goal.temperature).metrics)
    impulse = float(base.launch.impulse)
    rows = []
    for push, scale in [(t, 1.0) for t in PUSHES] + list(MORE):
        force = scale * impulse / push
        p = base.replace(launch=base.launch.replace(duration=push, force=force))
        m = metrics(p)
        row = {
            "push_s": push,
            "impulse_Ns": scale * impulse,
            "thrust_N": force,
            "exit_speed_mps": float(m.exit_speed),
            "hard_J": float(goal.value(m)),
            "pitch_deg": float(np.degrees(m.pitch_sub)),
            "load_N": float(m.peak_load),
        }
        rows.append(row)
        print(
            f"push {push:5.3f} s, impulse {row['impulse_Ns']:7.1f} N s, thrust "
            f"{force / 1e3:6.1f} kN: exit speed {row['exit_speed_mps']:.4f} m/s, "
            f"hard J {row['hard_J']:.4f}",
            flush=True,
        )
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
