"""One declaration per parameter: kind, unit, range, meaning and source.

Each field of the parameter dataclasses (sepjax.params) is declared once with
``key(...)``. From that declaration come the field's validation (range and
finiteness, at construction), the config schema and its type checks
(sepjax.config.SCHEMA), the values written back (config.as_run) and the
README's parameter table (config.parameter_table). ``check`` and ``must`` are
the one error format: ``key = value: must be allowed``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

NUM, INT, BOOL, STR, LIST, TRIM, PATH = (
    "number",
    "integer",
    "boolean",
    "string",
    "list",
    "trim",
    "path",
)


def show(value) -> str:
    """A value as it appears in an error message."""
    a = np.asarray(value)
    if a.dtype == object:
        return repr(value)
    return repr(a.item()) if a.ndim == 0 else repr(a.tolist())


def must(key: str, value, allowed: str) -> str:
    """The one error line: ``key = value: must be allowed``."""
    return f"{key} = {show(value)}: must be {allowed}"


def check(key: str, value, ok: bool, allowed: str) -> None:
    """Raise ``ValueError(must(key, value, allowed))`` unless ``ok``."""
    if not ok:
        raise ValueError(must(key, value, allowed))


X64_MESSAGE = (
    "sepjax computes in float64, and JAX is in 32-bit mode: call "
    'jax.config.update("jax_enable_x64", True) (or set JAX_ENABLE_X64=1) before '
    "building sepjax parameters"
)


def require_x64() -> None:
    """One-line ValueError unless JAX's 64-bit mode is on."""
    import jax

    if not jax.config.read("jax_enable_x64"):
        raise ValueError(X64_MESSAGE)


@dataclasses.dataclass(frozen=True)
class Range:
    """An interval; None is unbounded. ``open_low``/``open_high`` exclude the ends."""

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def holds(self, v) -> bool:
        v = np.asarray(v)
        ok = np.ones(v.shape, bool)
        if self.low is not None:
            ok &= v > self.low if self.open_low else v >= self.low
        if self.high is not None:
            ok &= v < self.high if self.open_high else v <= self.high
        return bool(np.all(ok))

    def describe(self, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        if self.high is None:
            return f"{'>' if self.open_low else '>='} {self.low:g}{u}"
        if self.low is None:
            return f"{'<' if self.open_high else '<='} {self.high:g}{u}"
        lo, hi = "(" if self.open_low else "[", ")" if self.open_high else "]"
        return f"in {lo}{self.low:g}, {self.high:g}{hi}{u}"


POSITIVE = Range(0.0, open_low=True)
NONNEGATIVE = Range(0.0)


@dataclasses.dataclass(frozen=True)
class Key:
    """What one parameter is. ``unit`` is the config's unit (degrees where
    ``degrees``; the code holds radians). ``derived`` says how a None default
    is computed; ``config`` False marks an internal field with no config key."""

    kind: str = NUM
    unit: str = ""
    range: Range | None = None
    doc: str = ""
    symbol: str = ""  # as in MODEL.md
    source: str = ""
    degrees: bool = False
    length: int | None = None  # a list of exactly this many numbers
    derived: str = ""
    static: bool = False
    config: bool = True
    per_gasket: bool = False  # a number (every gasket) or a list of one per gasket


def key(default=dataclasses.MISSING, unit: str = "", *, doc: str, **kw):
    """A dataclass field declared by a ``Key`` (its metadata ``key``); ``static=True``
    makes it pytree metadata (part of the compiled signature)."""
    k = Key(unit=unit, doc=doc, **kw)
    meta = {"key": k, "static": k.static}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def declared(cls):
    """``(name, Key)`` of every declared field of dataclass ``cls``, in order."""
    return [(f.name, f.metadata["key"]) for f in dataclasses.fields(cls) if "key" in f.metadata]


def validate_fields(obj, section: str) -> None:
    """Finiteness and declared range of every numeric field of ``obj``."""
    for name, k in declared(type(obj)):
        v = getattr(obj, name)
        if v is None or k.kind not in (NUM, INT, TRIM, LIST) or k.static:
            continue
        where = f"{section}.{name}"
        a = np.asarray(v)
        if k.per_gasket and a.ndim == 1:
            for i, x in enumerate(a):  # one line naming the gasket
                check(f"{where}[{i}]", x, bool(np.isfinite(x)), "a finite number")
                if k.range is not None:
                    check(f"{where}[{i}]", x, k.range.holds(x), k.range.describe(k.unit))
            continue
        if k.kind == LIST:
            if k.length is not None:
                check(
                    where,
                    a,
                    a.ndim >= 1 and a.shape[-1] == k.length,
                    f"a list of {k.length} numbers: {k.doc}",
                )
            else:
                check(where, a, a.ndim >= 1 and a.shape[-1] >= 1, "a non-empty list of numbers")
        check(where, a, bool(np.all(np.isfinite(a))), "a finite number")
        if k.range is not None:
            shown = np.degrees(a) if k.degrees else a
            check(where, shown, k.range.holds(shown), k.range.describe(k.unit))
