"""Output files (MODEL.md §10), written atomically: temporary file, then rename."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import tomli_w

from sepjax import metrics as mx
from sepjax.config import as_run


def atomic_write(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path`` and rename it into place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def trajectory_arrays(result, params) -> dict[str, np.ndarray]:
    """The trajectory.npz arrays, n real gaskets only."""
    tr = result.trajectory
    n = int(round(float(params.gaskets.count)))
    y = np.asarray(tr.y)
    return {
        "t": np.asarray(tr.t),
        "q": y[:, :6],
        "qdot": y[:, 6:],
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


def write_run(out: Path, result, params, *, plots: bool = True) -> dict:
    """Write trajectory.npz, summary.json, config.toml and the plots into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    arrays = trajectory_arrays(result, params)
    atomic_write(out / "trajectory.npz", lambda f: np.savez(f, **arrays))
    summary = summary_dict(result, params)
    write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    write_text(out / "config.toml", tomli_w.dumps(as_run(params)))
    if plots:
        from sepjax import plots as pl

        pl.write_all(out, arrays, params)
    return summary
