"""What every command shares, ``sepjax``'s and ``python -m optimize``'s: the process
setup, the exit statuses, the shared flags, joining a process group and the
out-dir policy."""

from __future__ import annotations

import argparse
import datetime as _dt
import os
import sys
from pathlib import Path

import jax

from sepjax import xla_cpu
from sepjax.config import ConfigError
from sepjax.output.files import clear_written

# Exit statuses beyond 0 (a valid separation) and 1 (a bug): bad input, a
# non-finite rollout, a failed separation (a strike or no exit; README "Exit status").
EXIT_USAGE, EXIT_NUMERICAL, EXIT_FAILED = 2, 3, 4
# A distributed run's process group could not be joined or lost a process.
EXIT_LOST = 5


FORCE_HELP = "remove the files sepjax wrote in a non-empty --out before, then write there"

# The persistent XLA compilation cache: a program compiled once on this machine
# is read back in later runs (README, "Compilation cache").
CACHE_ENV = "SEPJAX_CACHE_DIR"
CACHE_OFF = ("", "0", "off", "none")


def cache_dir() -> Path | None:
    """The compilation cache folder for sepjax's commands, or None when off:
    $SEPJAX_CACHE_DIR ('' or 'off' turns it off), else JAX's own
    $JAX_COMPILATION_CACHE_DIR when set, else $XDG_CACHE_HOME/sepjax/xla
    (~/.cache/sepjax/xla)."""
    if CACHE_ENV in os.environ:
        v = os.environ[CACHE_ENV].strip()
        return None if v.lower() in CACHE_OFF else Path(v).expanduser()
    if os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(os.environ["JAX_COMPILATION_CACHE_DIR"])
    home = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(home) / "sepjax" / "xla"


def setup_process() -> None:
    """What sepjax's commands set in the process they own: XLA:CPU's small-loop
    path (``xla_cpu``, before the first computation), float64 and the cache."""
    xla_cpu.configure()
    jax.config.update("jax_enable_x64", True)
    d = cache_dir()
    if d is not None:
        jax.config.update("jax_compilation_cache_dir", str(d))
        if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
            # every program of noticeable cost; a rollout takes 4–15 s to compile
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)


def check_environment() -> None:
    """ConfigError naming a sepjax environment variable with a value it cannot take."""
    from sepjax import stepform

    try:
        stepform.rk4_form()
    except ValueError as e:
        raise ConfigError(str(e)) from None


def out_args(p: argparse.ArgumentParser, *, plots: str | None = "skip the PNG figures") -> None:
    """--out, --force and --no-plots (``plots`` is its help; None: no such flag)."""
    p.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    if plots is not None:
        p.add_argument("--no-plots", action="store_true", help=plots)


def config_args(p: argparse.ArgumentParser):
    """The CONFIG argument and --set overrides every command takes."""
    p.add_argument("config", nargs="?", help="TOML config file (default: the paper case)")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config key (repeatable)",
    )


def distributed_args(p: argparse.ArgumentParser, what: str = "the sweep"):
    g = p.add_argument_group("across processes and hosts (README, 'Across processes and hosts')")
    g.add_argument(
        "--coordinator",
        metavar="HOST:PORT",
        help="process 0's address; every process runs the same command",
    )
    g.add_argument("--num-processes", type=int, metavar="N", help=f"processes in {what}")
    g.add_argument("--process-id", type=int, metavar="I", help="this process, 0 .. N-1")
    g.add_argument(
        "--distributed",
        action="store_true",
        help="join with the address, count and id read from the cluster's "
        "environment (SLURM, Open MPI, …)",
    )


def join(args, prog: str = "sepjax") -> bool:
    """Join the process group ``distributed_args`` named; False when none is."""
    named = (args.coordinator, args.num_processes, args.process_id)
    if not args.distributed and all(v is None for v in named):
        return False
    from sepjax import distributed

    try:
        group = distributed.Group(*named)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if args.out is None and args.resume is None:
        raise ConfigError(
            "--out: required across processes (every process names the same "
            "folder, on storage every process can read)"
        )
    try:
        distributed.start(group)
    except distributed.JoinError as e:
        lost(f"{prog}: error: {e}")
    return True


def lost(line: str):
    """Print ``line`` and end the process at once: JAX's own shutdown would wait
    for the lost process at a barrier and then abort with a stack trace."""
    print(line, file=sys.stderr, flush=True)
    sys.stdout.flush()
    os._exit(EXIT_LOST)


def out_dir(out: Path | None, force: bool) -> Path:
    if out is None:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / stamp
        i = 1
        while out.exists():
            out = Path("runs") / f"{stamp}-{i}"
            i += 1
    check_out(out, force)
    if out.is_dir() and any(out.iterdir()):
        clear_written(out)
    return out


def check_out(out: Path, force: bool) -> None:
    """ConfigError unless ``out`` can be written: absent, an empty folder, or
    ``force``. Changes nothing (every process of a distributed run checks)."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ConfigError(
            f"--out {out}: folder is not empty (--force removes what sepjax wrote there "
            "before and writes into it)"
        )


def warn_params(params) -> None:
    """The warnings a config's Params may earn: a coarse step, a nose out of the tube."""
    from sepjax.stability import coarse_step, nose_out_warning

    for msg in (coarse_step(params), nose_out_warning(params)):
        if msg is not None:
            print(f"sepjax: warning: {msg}", file=sys.stderr)
