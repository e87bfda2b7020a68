"""The run folder: settings, checkpoints, history and results, all written atomically.

run.json        settings and the baselines (what --resume needs)
config.toml     the configuration the run started from, trim solved
checkpoint.npz  z, counts, Adam state, best design so far, step, the designs Adam started from
history.csv     one row per step (and weight, for a Pareto front)
best.toml       the final integer design as a full config (hard contact)
result.json     its hard-mode J, design and §9 metrics
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import jax
import numpy as np
import tomli_w

from optimize.loop import HISTORY_COLUMNS, State
from sepjax.output.files import atomic_write, write_text

# run.json's layout; --resume refuses a folder written in another. A run.json from
# before the key existed is format 1 where it holds the seven baselines of today's
# uniform runs (graded runs have not changed since).
RUN_FORMAT = 1


def run_format(settings: dict) -> int:
    """The format of a run.json's ``settings``."""
    if "format" in settings:
        return int(settings["format"])
    if settings.get("layout") == "graded" or len(settings.get("refs", ())) == 7:
        return 1
    return 0


def check_run_format(settings: dict, out: Path) -> None:
    """ValueError, in one line, unless ``settings`` (run.json in ``out``) is this format."""
    found = run_format(settings)
    if found != RUN_FORMAT:
        raise ValueError(
            f"--resume {out}: run.json is format {found}, this optimiser reads format "
            f"{RUN_FORMAT}; start a new run"
        )


def read_json(path: Path):
    return json.loads(Path(path).read_text())


def write_toml(path: Path, tree: dict) -> None:
    write_text(path, tomli_w.dumps(tree))


def write_history(path: Path, history, *, pareto_weights=None) -> None:
    """history.csv: floats in full precision (repr) so they read back exactly."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    cols = HISTORY_COLUMNS if pareto_weights is None else ("weight",) + HISTORY_COLUMNS
    w.writerow(cols)
    for k, step, *vals in history:
        row = [int(step)] + [repr(float(v)) for v in vals]
        if pareto_weights is not None:
            row = [repr(float(pareto_weights[k]))] + row
        w.writerow(row)
    write_text(path, buf.getvalue())


def read_history(path: Path, *, pareto_weights=None) -> list:
    rows = []
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        for row in r:
            if pareto_weights is not None:
                k = int(np.argmin(np.abs(np.asarray(pareto_weights) - float(row[0]))))
                row = row[1:]
            else:
                k = 0
            rows.append((k, int(row[0]), *(float(v) for v in row[1:])))
    if header[-1] != "spacing":
        raise ValueError(f"{path}: unexpected header {header} (a history.csv ends with spacing)")
    return rows


def save_checkpoint(out: Path, state: State, *, pareto_weights=None) -> None:
    """history.csv, then checkpoint.npz. A kill between the two leaves a history
    longer than the checkpoint, never shorter; a resume keeps the rows before the
    checkpoint's step."""
    leaves = jax.tree_util.tree_leaves(state.opt_state)
    arrays = {f"opt_{i}": np.asarray(a) for i, a in enumerate(leaves)}
    arrays.update(
        step=np.asarray(state.step),
        z=state.z,
        count=state.count,
        best_z=state.best_z,
        best_objective=state.best_objective,
        start=state.start,
    )
    write_history(out / "history.csv", state.history, pareto_weights=pareto_weights)
    atomic_write(out / "checkpoint.npz", lambda f: np.savez(f, **arrays))


def load_checkpoint(out: Path, template: State, *, pareto_weights=None) -> State:
    """Restore a State; ``template`` gives the Adam state's structure."""
    with np.load(out / "checkpoint.npz") as f:
        data = {k: f[k] for k in f.files}
    if "count" not in data or data["z"].shape != template.z.shape:
        raise ValueError(
            f"{out}/checkpoint.npz: written by an older optimiser (the count was "
            "relaxed then); start a new run"
        )
    treedef = jax.tree_util.tree_structure(template.opt_state)
    n = treedef.num_leaves
    opt_state = jax.tree_util.tree_unflatten(treedef, [data[f"opt_{i}"] for i in range(n)])
    step = int(data["step"])
    history = [
        r for r in read_history(out / "history.csv", pareto_weights=pareto_weights) if r[1] < step
    ]
    return State(
        step,
        data["z"],
        data["count"],
        opt_state,
        data["best_z"],
        data["best_objective"],
        history,
        data["start"],
    )
