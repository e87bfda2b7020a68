"""Issue 13's accelerator row: batch throughput at B = 4096 and 65 536, float64.

Not a test. Runs ``sepjax.batch.evaluate`` on JAX's default backend (a GPU where
one is installed and visible) over B copies of the default case whose gasket
stiffness spans 5e5–7.5e5 N/m, and prints rollouts per second (the median of
``--repeat`` warm runs; the first chunk's compilation is excluded):

    python benchmarks/accelerator.py [--json FILE] [--sizes 4096 65536] [--chunk N]

On a machine without an accelerator it stops with one line, unless
``--allow-cpu`` (for checking the script itself at small sizes, e.g.
``--allow-cpu --sizes 64 128``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from sepjax import batch  # noqa: E402
from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402


def family(b: int):
    """B samples of the default case, k_e from 5e5 to 7.5e5 N/m, stacked without
    building (and trimming) B configs: the stiffness moves no trim input."""
    p, _ = prepare(Config.load(None))
    k = 5e5 * (1 + 0.5 * np.arange(b) / b)

    def leaf(path, x):  # unflattened as a batch, as batch.stack does (no validation)
        if [getattr(q, "name", None) for q in path[-2:]] == ["gaskets", "stiffness"]:
            return k
        return np.broadcast_to(np.asarray(x), (b, *np.shape(x))).copy()

    return jax.tree_util.tree_map_with_path(leaf, p)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[4096, 65536])
    ap.add_argument("--chunk", type=int, default=4096, help="samples per compiled call")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--allow-cpu", action="store_true", help="run on the CPU as well")
    a = ap.parse_args(argv)
    backend = jax.default_backend()
    if backend == "cpu" and not a.allow_cpu:
        print(
            "accelerator.py: JAX sees no accelerator (backend cpu); the row needs a GPU "
            "(--allow-cpu runs it anyway)",
            file=sys.stderr,
        )
        return 2
    res = {
        "date": time.strftime("%Y-%m-%d"),
        "jax": jax.__version__,
        "backend": backend,
        "devices": [str(d) for d in jax.devices()],
        "dtype": "float64",
    }
    for b in a.sizes:
        stacked = family(b)
        chunk = min(b, a.chunk)
        status = batch.evaluate(stacked, chunk=chunk).status  # compiles the chunk's program
        assert np.all(status == batch.OK), "a sample failed"
        times = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            jax.block_until_ready(batch.evaluate(stacked, chunk=chunk).status)
            times.append(time.perf_counter() - t)
        rate = b / statistics.median(times)
        res[f"batch{b}_rollouts_per_s"] = rate
        print(f"batch {b} (chunks of {chunk}) on {backend}: {rate:.1f} rollouts/s")
    if a.json:
        a.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
