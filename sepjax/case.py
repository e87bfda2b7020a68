"""A configuration made runnable: its ``Params``, with the trim solved where asked.

``Config`` (sepjax.config) only reads and checks keys; the trim solve
(MODEL.md §6) is physics and lives in ``sepjax.trim``. This module joins the
two, so the config layer never calls the solver.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from sepjax import trim as trim_mod
from sepjax.config import Config, ConfigError
from sepjax.params import Params
from sepjax.trim import Trim


def prepare(cfg: Config, *, relaxed_count: bool = False) -> tuple[Params, Trim | None]:
    """``(params, trim)``: the config's Params, trimmed when its trim keys say "trim"
    (``trim`` is then a ``trim.Trim``, else None). Errors are one-line ``ConfigError``s."""
    params = cfg.build(relaxed_count=relaxed_count)
    if not cfg.needs_trim:
        return params, None
    try:
        return trim_mod.apply(params)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def load(
    path: str | Path | None = None, overrides: Sequence[str] = (), **kw
) -> tuple[Params, Trim | None]:
    """``prepare(Config.load(path, overrides))``."""
    return prepare(Config.load(path, overrides), **kw)
