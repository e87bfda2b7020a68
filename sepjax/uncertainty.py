"""Uncertain launch conditions: a config's ``[uncertainty]`` table (MODEL.md §13).

::

    [uncertainty]
    seed = 0                                      # the draws change only with it
    samples = 32                                  # conditions per robust-design step
    "uuv.speed" = "uniform:0.5:2.0"               # low, high
    "uuv.pitch" = "normal:10:2"                   # mean, std [, low, high]: truncated
    "gaskets.stiffness" = "relative_normal:0:0.1" # value × (1 + N(0, 0.1)), per gasket
    "launch.force" = "relative_uniform:-0.05:0.05"

Each entry names a real-valued key of [env], [uuv], [sub], [tube], [gaskets] or
[launch] (config units: degrees for angles). ``uniform`` and ``normal`` give
the key's value; ``relative_uniform`` and ``relative_normal`` a relative
change of whatever value the key has, so they also apply on top of a design
that the optimiser sets. ``gaskets.stiffness`` draws one relative change per
gasket slot (a manufacturing tolerance); every other key one per condition.
A normal may be truncated to ``[low, high]`` (redrawn until inside).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, NoReturn

import jax
import jax.numpy as jnp
import numpy as np

from sepjax import keypath
from sepjax.config import KEYS, ConfigError
from sepjax.derived import DERIVED
from sepjax.keypath import KeyPath
from sepjax.keys import NUM

if TYPE_CHECKING:
    from sepjax.params import Params

KINDS = ("uniform", "normal", "relative_uniform", "relative_normal")
PER_GASKET = ("gaskets.stiffness",)
SETTINGS = {"seed": 0, "samples": 32}  # defaults
SECTIONS = ("env", "uuv", "sub", "tube", "gaskets", "launch")


@dataclasses.dataclass(frozen=True)
class Distribution:
    """One uncertain key: ``kind`` with parameters (a, b) and optional bounds."""

    path: KeyPath
    kind: str
    a: float
    b: float
    low: float = -np.inf
    high: float = np.inf

    @property
    def relative(self) -> bool:
        return self.kind.startswith("relative_")

    def draw(self, rng: np.random.Generator, shape) -> np.ndarray:
        """Values (or relative changes) of ``shape``; normals redrawn into [low, high]."""
        if self.kind.endswith("uniform"):
            return rng.uniform(self.a, self.b, shape)
        out = rng.normal(self.a, self.b, shape)
        for _ in range(1000):
            bad = (out < self.low) | (out > self.high)
            if not bad.any():
                return out
            out[bad] = rng.normal(self.a, self.b, int(bad.sum()))
        raise ConfigError(
            f"uncertainty.{self.path}: bounds [{self.low:g}, {self.high:g}] "
            f"hold almost none of normal({self.a:g}, {self.b:g})"
        )


@dataclasses.dataclass(frozen=True)
class Uncertainty:
    """The parsed [uncertainty] table."""

    distributions: tuple[Distribution, ...]
    seed: int = SETTINGS["seed"]
    samples: int = SETTINGS["samples"]

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(str(d.path) for d in self.distributions)


def flatten(table: dict, prefix: str = "") -> dict:
    """TOML's dotted keys nest (``uuv.speed = …`` is {"uuv": {"speed": …}}): flatten."""
    out = {}
    for k, v in table.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


def _bad(where: str, what: str) -> NoReturn:
    raise ConfigError(f"{where}: {what}")


def parse(table: dict) -> Uncertainty:
    """An ``Uncertainty`` from the [uncertainty] table; one-line ConfigError on bad input."""
    if not isinstance(table, dict):
        _bad("[uncertainty]", 'must be a table of section.key = "kind:a:b" entries')
    flat = flatten(table)
    settings = dict(SETTINGS)
    for name in SETTINGS:
        if name in flat:
            v = flat.pop(name)
            low = 0 if name == "seed" else 1
            if not isinstance(v, int) or isinstance(v, bool) or v < low:
                _bad(f"uncertainty.{name} = {v!r}", f"must be an integer >= {low}")
            settings[name] = v
    dists = []
    for key, spec in flat.items():
        where = f"uncertainty.{key}"
        path = KeyPath.parse(key)
        if path is None or path.index is not None or path.factor:
            _bad(where, "must name a config key as section.key")
        k = KEYS.get(path.section, {}).get(path.name)
        if path.section not in SECTIONS or k is None or k.kind != NUM:
            _bad(where, "must be a real-valued key of [" + "], [".join(SECTIONS) + "]")
        if path.key in DERIVED:
            _bad(where, "is a derived key; make the keys it is derived from uncertain")
        form = "kind:a:b with kind in " + ", ".join(KINDS) + " (normals: kind:mean:std[:low:high])"
        if not isinstance(spec, str) or spec.count(":") not in (2, 4):
            _bad(where, f"{spec!r} must be a string {form}")
        kind, *texts = spec.split(":")
        try:
            nums = [float(x) for x in texts]
        except ValueError:
            _bad(where, f"{spec!r}: the numbers of {form}")
        if kind not in KINDS:
            _bad(where, f"distribution {kind!r} must be one of {', '.join(KINDS)}")
        if not all(np.isfinite(nums)):
            _bad(where, f"{spec!r}: the numbers must be finite")
        if kind.endswith("uniform"):
            if len(nums) != 2 or not nums[0] <= nums[1]:
                _bad(where, f"{spec!r} must be {kind}:low:high with low <= high")
        elif nums[1] < 0 or (len(nums) == 4 and not nums[2] <= nums[0] <= nums[3]):
            _bad(
                where,
                f"{spec!r} must be {kind}:mean:std[:low:high] with std >= 0 and "
                "low <= mean <= high",
            )
        dists.append(Distribution(path, kind, *nums))
    return Uncertainty(tuple(dists), settings["seed"], settings["samples"])


def draw(unc: Uncertainty, max_count: int, samples: int | None = None, seed: int | None = None):
    """{key: values}: (M,) per condition, (M, max_count) per gasket slot.

    The same (seed, samples) always give the same draws: common random
    numbers across the optimiser's steps. Each key has its own stream.
    """
    m = unc.samples if samples is None else samples
    seed = unc.seed if seed is None else seed
    out = {}
    for i, d in enumerate(unc.distributions):
        rng = np.random.default_rng([seed, i])
        shape = (m, max_count) if (d.relative and d.path.key in PER_GASKET) else (m,)
        out[str(d.path)] = d.draw(rng, shape)
    return out


def apply(params: Params, unc: Uncertainty, row: dict, derived, retrim: bool):
    """``params`` under one condition ``row`` {key: value} (traceable): set or scale each
    key, derive the derived defaults again, re-solve the trim where the config trims."""
    return apply_keys(params, signature(unc), row, derived, retrim)


def signature(unc: Uncertainty) -> tuple:
    """What applying a condition depends on beyond the drawn values: (KeyPath, relative)
    per key. Two tables with the same signature share one compiled program."""
    return tuple((d.path, d.relative) for d in unc.distributions)


def apply_keys(params: Params, sig: tuple, row: dict, derived, retrim: bool):
    """``apply`` by ``signature``."""
    for path, relative in sig:
        v = row[str(path)]
        params = keypath.put(params, path, keypath.get(params, path) * (1.0 + v) if relative else v)
    params = keypath.rederive(params, derived)
    return keypath.retrim(params) if retrim else params


def batched(params: Params, unc: Uncertainty, rows: dict, derived, retrim: bool):
    """``params`` under every condition of ``rows`` (each value with a leading axis M)."""
    rows = {k: jnp.asarray(v) for k, v in rows.items()}
    return jax.vmap(lambda r: apply(params, unc, r, derived, retrim))(rows)


def of_config(cfg) -> Uncertainty | None:
    """The config's [uncertainty] table parsed, or None when it has none."""
    table = cfg.values.get("uncertainty")
    return None if table is None else parse(table)
