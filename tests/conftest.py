import os
import tempfile

# One persistent XLA cache per test session, shared with the subprocesses the
# tests start (the SIGKILL test, the sharded run, the notebook kernels), so a
# program compiled once is not compiled again in another process.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", tempfile.mkdtemp(prefix="sepjax-xla-"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# Two xdist workers share two cores: XLA:CPU's own thread pool in each would only
# contend with the other worker (about 10 % less CPU time measured on the robust,
# sensitivity and objective tests). This suite is mostly compilation, and XLA:CPU's
# fusion emitters take each fused kernel through its own MLIR pipeline. Its older
# emitters compile a rollout in about 40 % less time (2.44 s against 1.44 s; a
# rerun 0.026 s against 0.023 s), and the whole suite in 27 % less (6:17
# against 8:37 here; benchmarks/RESULTS.md, "The suite on XLA:CPU's older
# emitters"). Results agree to rounding: test_xla_cpu starts a child on the
# commands' path, which keeps the default emitters, and compares its rollout with
# this process's to 1e-12. The notebook kernels and most subprocesses inherit
# these flags; that child and test_batch's sharded one set their own.
# Every entry must start with "--": XLA silently drops whatever follows one that
# does not.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false --xla_cpu_use_fusion_emitters=false"
)

# XLA:CPU's small-loop path (sepjax.xla_cpu) makes a run 2–5 × faster but compiles
# no faster, and this suite is mostly compilation: it keeps XLA's default path,
# which is also what the commands' children inherit. test_xla_cpu checks that the
# commands' path gives the same results.
os.environ.setdefault("SEPJAX_XLA_CPU", "off")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)

from sepjax.case import prepare  # noqa: E402
from sepjax.config import Config  # noqa: E402


def make_params(*overrides, **kw):
    """Params from the default config with ``section.key=value`` overrides."""
    return prepare(Config.load(None, list(overrides)), **kw)[0]


def assert_same_program_results(a, b, err_msg=""):
    """Results of two different compiled programs (another segment length, another
    call pattern): equal to 1e-12 relative, each leaf's atol 1e-12 of its largest
    finite magnitude. Bit-for-bit holds only for reruns of one program: XLA may fuse
    the same arithmetic differently across programs, and another CPU rounds it
    another way (seen: one ulp in a saved sample)."""
    import numpy as np

    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        big = np.max(np.abs(x), initial=0.0, where=np.isfinite(x)) if x.size else 0.0
        np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12 * big, err_msg=err_msg)


# A shortened paper case for the optimiser tests: 0.05 s of stage 1, exit near
# 0.56 s, 2800 RK4 steps of 0.25 ms.
SHORT = ("sim.duration=0.7", "launch.time=0.05", "sim.dt=2.5e-4")


@pytest.fixture(scope="session")
def short_params():
    """The short case in smooth contact, the mode the optimiser differentiates."""
    return make_params(*SHORT, 'sim.contact="smooth"')


@pytest.fixture(scope="session")
def w05(tmp_path_factory):
    """``python -m optimize --weight 0.5 --steps 12`` on the short case, once per worker
    (its tests share the xdist group "w05")."""
    from optimize import cli

    out = tmp_path_factory.mktemp("w05")
    sets = [a for s in SHORT for a in ("--set", s)]
    assert cli.main(["--weight", "0.5", "--steps", "12", "--out", str(out), "--force", *sets]) == 0
    return out


# The optimiser's Pareto run of test_optimize, which test_distributed repeats over
# two processes: both in the xdist group "distributed", so it runs once.
PARETO = ("--pareto", "2", "--steps", "4", "--screen", "0")


@pytest.fixture(scope="session")
def pareto(tmp_path_factory):
    """``python -m optimize --pareto 2 --steps 4 --screen 0`` on the short case, in this process."""
    from optimize import cli

    out = tmp_path_factory.mktemp("pareto") / "run"
    sets = [a for s in SHORT for a in ("--set", s)]
    assert cli.main([*PARETO, *sets, "--out", str(out)]) == 0
    return out


# Files whose tests take longest start first, so the two workers finish together
# (longest-first packing); within a file the order is unchanged. An xdist group runs
# as one unit from its first test on, so the "distributed" and "graded" groups lead.
# Seconds per file in one full run's --durations (2026-12-18, benchmarks/RESULTS.md):
# graded 203, distributed 168, notebooks 154, optimize 93, launch 88, calibrate 74.
HEAVY_FIRST = (
    "test_distributed.py",
    "test_graded.py",
    "test_notebooks.py",
    "test_optimize.py",
    "test_launch.py",
    "test_calibrate.py",
    "test_objective.py",
    "test_robust.py",
    "test_readme.py",
    "test_sensitivity.py",
    "test_hydro.py",
    "test_batch.py",
    "test_added_mass.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
