"""Output files (MODEL.md §10), written atomically: temporary file, then rename."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import tomli_w

from sepjax import kinematics as kin
from sepjax import metrics as mx
from sepjax.config import as_run
from sepjax.output.files import atomic_write, write_record, write_text


def trajectory_arrays(result, params) -> dict[str, np.ndarray]:
    """The trajectory.npz arrays, n real gaskets only."""
    tr = result.trajectory
    n = int(round(float(params.gaskets.count)))
    y = np.asarray(tr.y)
    return {
        "t": np.asarray(tr.t),
        "q": kin.positions(y),
        "qdot": kin.velocities(y),
        "stage": np.asarray(tr.stage).astype(np.int8),
        "compression_left": np.asarray(tr.compression_left)[:, :n],
        "compression_right": np.asarray(tr.compression_right)[:, :n],
        "force_left": np.asarray(tr.force_left),
        "force_right": np.asarray(tr.force_right),
    }


def trim_dict(params) -> dict:
    u = params.uuv
    return {
        "thrust_N": float(u.thrust),
        "elevator_moment_Nm": float(u.elevator_moment),
        "alpha_deg": math.degrees(float(u.alpha)),
    }


def summary_dict(result, params) -> dict:
    out = mx.summary(result.metrics, params)
    out["trim"] = trim_dict(params)
    return out


def write_run(out: Path, result, params) -> dict:
    """Write trajectory.npz, summary.json and config.toml into ``out``; returns the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = trajectory_arrays(result, params)
    atomic_write(out / "trajectory.npz", lambda f: np.savez(f, **arrays))
    summary = summary_dict(result, params)
    write_record(out / "summary.json", summary)
    write_text(out / "config.toml", tomli_w.dumps(as_run(params)))
    return summary
