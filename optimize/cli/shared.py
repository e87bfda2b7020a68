"""What the optimiser's run kinds share: progress lines, the settings run.json
starts from, a design's metric row and the conclusion of a uniform run."""

from __future__ import annotations

import sys

import numpy as np

from optimize import design as dz
from optimize import loop, store
from optimize.constraints import feasible, rows, violations
from sepjax import metrics as mx
from sepjax import uncertainty as un
from sepjax.config import Config, ConfigError
from sepjax.keys import must


def say(write: bool, line: str) -> None:
    """A progress line on stderr, from the process that writes (all but one are quiet)."""
    if write:
        print(line, file=sys.stderr)


def bad(name, value, allowed):
    raise ConfigError(must(name, value, allowed))


def settings(a, weights, refs, steps) -> dict:
    return {
        "format": store.RUN_FORMAT,
        "weights": [float(w) for w in weights],
        "pareto": a.pareto is not None,
        "screen": a.screen,
        "steps": steps,
        "lr": a.lr,
        "temperature": a.temperature,
        "checkpoint_every": a.checkpoint_every,
        "refs": [float(r) for r in refs],
        "optimizer": "adam (optax.scale_by_adam), cosine-decayed step size",
    }


def metrics_row(terms, i, params) -> dict:
    m = mx.Metrics(*(np.asarray(v)[i] for v in terms.metrics))
    return mx.summary(m, params)


def conclude(s, setup, state, interrupted):
    """The hard-mode results of every weight (result.json rows) and the first weight's
    candidates' J, from the candidates, the polish and the full-run check."""
    designs, searched, tried = loop.candidates(state, setup)
    designs, searched = loop.polish(setup, designs, searched)
    winners = loop.verify(setup, designs)
    moved = np.abs(np.asarray(winners.objective) - np.asarray(searched.objective))
    if np.any(moved > 1e-9):  # stage 2 is the same run: J should not move
        print(
            f"optimize: warning: the full run moves J by up to {moved.max():.3g} from the "
            "shortened search's value",
            file=sys.stderr,
        )
    best_smooth = loop.designs_of(state.best_z, state.count, setup.bounds)
    results = []
    for i, w in enumerate(s["weights"]):
        k, n, sp = (float(v) for v in designs[i])
        params = dz.apply(setup.hard, dz.Design(k, n, sp))
        summary = metrics_row(winners, i, params)
        m = mx.Metrics(*(np.asarray(v)[i] for v in winners.metrics))
        limits = setup.obj_hard.limits(i)
        g = np.asarray(violations(m, tuple(limits), tuple(limits.values())))
        results.append(
            {
                "weight": float(w),
                "objective": float(winners.objective[i]),
                "pitch_term": float(winners.pitch_term[i]),
                "load_term": float(winners.load_term[i]),
                "penalty": float(winners.penalty[i]),
                "design": {"stiffness": k, "count": int(round(n)), "spacing": sp},
                "smooth": {
                    "objective": float(state.best_objective[i]),
                    "design": dz.Design(*best_smooth[i]).as_dict(),
                },
                "metrics": summary,
                "constraints": rows(summary, g, limits),
                "feasible": feasible(g, mx.status(m)),
                "steps": state.step,
                "interrupted": interrupted,
                "contact": "hard",
            }
        )
    return results, tried


def uncertainty_of(cfg: Config) -> un.Uncertainty:
    """The config's [uncertainty] table for --robust; one line where it names no key."""
    unc = un.of_config(cfg)
    if unc is None or not unc.distributions:
        raise ConfigError(
            "--robust: the config has no [uncertainty] table naming a key "
            '(e.g. "uuv.speed" = "uniform:0.5:2.0"; MODEL.md §13)'
        )
    return unc
