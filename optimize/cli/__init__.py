"""python -m optimize: tune the gasket design against J (MODEL.md §9): the uniform
layout (k_e, n, Δl), or with --layout graded a stiffness per gasket and per wall and
free positions under the constraints of the config's [design] table.

python -m optimize [CONFIG] --weight W --steps N --out DIR [--set section.key=value ...]
python -m optimize [CONFIG] --weight W --layout graded [--vibration-weight V] --out DIR
python -m optimize [CONFIG] --weight W --launch shaped [--layout graded] --out DIR
python -m optimize [CONFIG] --weight W --evaluate [--design stiffness=..,count=..,spacing=..] [--json]
python -m optimize [CONFIG] --pareto K --steps N --out DIR
python -m optimize --resume DIR [--steps N]
python -m optimize CONFIG --weight W --robust mean|cvar:0.9 [--samples M] --out DIR
python -m optimize CONFIG --weight W --layout graded --robust cvar:0.9 [--samples M] --out DIR

With --robust, CONFIG's [uncertainty] table gives the launch conditions
(MODEL.md §13): the nominal optimum is found first, then refined against the
mean or the CVaR of J over M sampled conditions, and both designs are scored
in hard mode on a fresh sample of 256 conditions (result.json). With --layout
graded, the graded run's every J is the measure over the M conditions and every
[design] limit holds in each of them (MODEL.md §13).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from optimize import loop, robust
from optimize import objective as ob
from optimize.cli import evaluate, run_graded, run_robust, run_uniform, shared
from sepjax import batch, distributed
from sepjax import uncertainty as un
from sepjax.commands.common import (
    EXIT_USAGE,
    FORCE_HELP,
    check_environment,
    check_out,
    config_args,
    distributed_args,
    join,
    lost,
    setup_process,
)
from sepjax.config import ConfigError


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m optimize",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    config_args(ap)
    ap.add_argument("--weight", type=float, help="w in [0, 1]: 1 weighs pitch only, 0 load only")
    ap.add_argument("--steps", type=int, help=f"Adam steps (default {loop.STEPS})")
    ap.add_argument("--out", type=Path, help="output folder (default: runs/<date-time>)")
    ap.add_argument("--force", action="store_true", help=FORCE_HELP)
    ap.add_argument("--resume", type=Path, metavar="DIR", help="continue the run in DIR")
    ap.add_argument("--evaluate", action="store_true", help="print J and its gradient only")
    ap.add_argument("--design", help="with --evaluate: stiffness=..,count=..,spacing=..")
    ap.add_argument("--json", action="store_true", help="with --evaluate: print JSON")
    ap.add_argument("--pareto", type=int, metavar="K", help="K weights in [0, 1], vmapped")
    ap.add_argument(
        "--lr",
        type=float,
        default=0.1,
        help="Adam step size on the unconstrained design (default 0.1)",
    )
    ap.add_argument(
        "--count-width",
        type=float,
        default=0.25,
        help="with --evaluate: τ_n of the relaxed count, for ∂J/∂n (MODEL.md §8, default 0.25)",
    )
    ap.add_argument(
        "--temperature",
        type=float,
        default=ob.DEFAULT_TEMPERATURE,
        help="smooth-max temperature as a fraction of the baseline maxima (default 0.01)",
    )
    ap.add_argument(
        "--screen",
        type=int,
        default=loop.SCREEN,
        metavar="N",
        help="hard-mode designs screened over the bounds before the gradient "
        f"steps, each weight starting from its best (0: start from the config's "
        f"design; default {loop.SCREEN})",
    )
    ap.add_argument(
        "--checkpoint-every",
        type=int,
        default=5,
        metavar="N",
        help="write a checkpoint every N steps (default 5)",
    )
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    ap.add_argument(
        "--layout",
        choices=("uniform", "graded"),
        default="uniform",
        help="uniform: one k_e, n and spacing (default); graded: a stiffness per "
        "gasket and per wall, and the positions, under CONFIG's [design] table",
    )
    ap.add_argument(
        "--launch",
        choices=("constant", "shaped"),
        default="constant",
        help="constant: CONFIG's launch thrust (default); shaped: the knot forces of a "
        "piecewise-linear push are design variables too, at the impulse and push "
        "length of [design] impulse_Ns and max_push_s (default: CONFIG's), under "
        "max_thrust_N (MODEL.md §4.4); alone, or with --layout graded",
    )
    ap.add_argument(
        "--vibration-weight",
        type=float,
        default=0.0,
        metavar="V",
        help="with --layout graded: adds V times the vibration load over the "
        "baseline's to J (MODEL.md §9; default 0)",
    )
    ap.add_argument(
        "--robust",
        metavar="MEASURE",
        help="minimise the mean or cvar:a (e.g. cvar:0.9) of J over the conditions "
        "of the config's [uncertainty] table (MODEL.md §13)",
    )
    ap.add_argument(
        "--samples",
        type=int,
        metavar="M",
        help="with --robust: conditions per step (default: [uncertainty] samples, "
        f"else {un.SETTINGS['samples']})",
    )
    ap.add_argument(
        "--robust-steps",
        type=int,
        metavar="N",
        help=f"with --robust: Adam steps on the robust objective (default {robust.STEPS})",
    )
    ap.add_argument(
        "--nominal",
        type=Path,
        metavar="DIR",
        help="with --robust: take the nominal optimum from DIR/result.json of an "
        "earlier run at the same weight instead of searching for it",
    )
    ap.add_argument(
        "--fresh-samples",
        type=int,
        default=robust.FRESH_SAMPLES,
        metavar="M",
        help="with --robust: conditions of the final hard-mode evaluation "
        f"(default {robust.FRESH_SAMPLES})",
    )
    distributed_args(ap, "the run")
    return ap


def _then(a) -> str:
    """What to do after a run across processes stopped early."""
    folder = a.resume or a.out
    if a.robust is None and (folder / "checkpoint.npz").is_file():
        return f"continue from its last checkpoint with python -m optimize --resume {folder}"
    return "run it again (no checkpoint was written)"


def _check_args(a):
    if a.weight is not None and not (math.isfinite(a.weight) and 0 <= a.weight <= 1):
        shared.bad("--weight", a.weight, "in [0, 1]")
    if a.steps is not None and a.steps < 1:
        shared.bad("--steps", a.steps, "an integer >= 1")
    if not (math.isfinite(a.lr) and a.lr > 0):
        shared.bad("--lr", a.lr, "> 0")
    if not (math.isfinite(a.count_width) and a.count_width > 0):
        shared.bad("--count-width", a.count_width, "> 0")
    if not (math.isfinite(a.temperature) and 0 < a.temperature <= 1):
        shared.bad("--temperature", a.temperature, "in (0, 1]")
    if a.screen < 0:
        shared.bad("--screen", a.screen, "an integer >= 0")
    if a.checkpoint_every < 1:
        shared.bad("--checkpoint-every", a.checkpoint_every, "an integer >= 1")
    if a.pareto is not None and a.pareto < 2:
        shared.bad("--pareto", a.pareto, "an integer >= 2")
    if a.robust is not None:
        robust.parse_measure(a.robust)
        for flag, given in (
            ("--pareto", a.pareto is not None),
            ("--evaluate", a.evaluate),
            ("--resume", a.resume is not None),
        ):
            if given:
                raise ConfigError(f"--robust: cannot be combined with {flag}")
    elif a.samples is not None or a.robust_steps is not None or a.nominal is not None:
        raise ConfigError("--samples, --robust-steps, --nominal: only with --robust")
    if a.samples is not None and a.samples < 2:
        shared.bad("--samples", a.samples, "an integer >= 2")
    if a.robust_steps is not None and a.robust_steps < 1:
        shared.bad("--robust-steps", a.robust_steps, "an integer >= 1")
    if a.fresh_samples < 1:
        shared.bad("--fresh-samples", a.fresh_samples, "an integer >= 1")
    if a.resume is None and a.pareto is None and a.weight is None:
        raise ConfigError("--weight: required (a number in [0, 1]) unless --pareto or --resume")


def main(argv=None) -> int:
    setup_process()  # the application owns the process
    a = parser().parse_args(argv)
    try:
        check_environment()
        _check_args(a)
        if a.evaluate:
            if a.weight is None:
                raise ConfigError("--weight: required with --evaluate (a number in [0, 1])")
            if a.distributed or any(
                v is not None for v in (a.coordinator, a.num_processes, a.process_id)
            ):
                raise ConfigError(
                    "--evaluate: runs in one process (no --coordinator, "
                    "--num-processes, --process-id, --distributed)"
                )
            return evaluate.run(a)
        if a.resume is None and a.out is not None:
            check_out(a.out, a.force)  # in every process, before any joins the others
        if a.layout == "graded" or a.launch == "shaped" or run_graded.resumes(a):
            return run_graded.run(a)
        joined = join(a, "optimize")
        write = not joined or distributed.writes()
        try:
            return run_robust.run(a, write) if a.robust is not None else run_uniform.run(a, write)
        except batch.ProcessGroupLost as e:
            lost(f"optimize: error: lost the process group ({e}); {_then(a)}")
        except KeyboardInterrupt:
            if not joined:
                raise
            # one process finishes its run; across processes the others may be a step apart
            lost(f"optimize: interrupted; a run across processes stops at once; {_then(a)}")
    except ConfigError as e:
        print(f"optimize: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except ValueError as e:
        print(f"optimize: error: {e}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
