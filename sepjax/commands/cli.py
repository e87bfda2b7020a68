"""The ``sepjax`` program: its parser and dispatch. Each subcommand lives in a module
of its own in sepjax/commands/ and registers its parser with ``set_defaults(func=…)``."""

from __future__ import annotations

import argparse
import sys

from sepjax.commands import calibrate, fit_hydro, reproduce, sensitivity, simulate, sweep
from sepjax.commands.common import EXIT_USAGE, check_environment, setup_process
from sepjax.config import ConfigError


def parser() -> argparse.ArgumentParser:
    from sepjax import __version__

    ap = argparse.ArgumentParser(
        prog="sepjax",
        description="Simulate a sub-vehicle's launch from a UUV's vertical tube lined with "
        "elastic gaskets (the model: MODEL.md in the repository).",
        epilog="exit status: 0 a valid separation, 2 bad input, 3 the state went non-finite, "
        "4 a failed separation (a strike or no exit; the outputs are still written, flagged)",
    )
    ap.add_argument("--version", action="version", version=f"sepjax {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)
    simulate.add_parsers(sub)
    sweep.add_parser(sub)
    fit_hydro.add_parser(sub)
    reproduce.add_parser(sub)
    calibrate.add_parser(sub)
    sensitivity.add_parser(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    setup_process()  # the application owns the process
    args = parser().parse_args(argv)
    try:
        check_environment()
        return args.func(args)
    except ConfigError as e:
        print(f"sepjax: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("sepjax: interrupted; files already written are complete", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
