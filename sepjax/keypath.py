"""A config key as an address into ``Params``, read and set in config units.

``section.key`` names a number, ``section.key[i]`` one element of a list and
``section.key*`` a factor on all of it. ``get`` and ``put`` work in the config's
units (degrees where the key is an angle) on concrete or traced parameters, so
``sepjax calibrate``, ``sepjax sensitivity`` and the sampled conditions of a
robust design (MODEL.md §13) change a key the way a config file would.
"""

from __future__ import annotations

import dataclasses
import re
from typing import TYPE_CHECKING

import jax.numpy as jnp

from sepjax import trim as trim_mod
from sepjax.config import KEYS
from sepjax.derived import DERIVED, derive

if TYPE_CHECKING:
    from sepjax.params import Params

PATTERN = re.compile(r"^(\w+)\.(\w+)(?:\[(\d+)\]|(\*))?$")


@dataclasses.dataclass(frozen=True)
class KeyPath:
    """``section.name``, with a list ``index`` or ``factor`` on the whole value."""

    section: str
    name: str
    index: int | None = None
    factor: bool = False

    @classmethod
    def parse(cls, text) -> KeyPath | None:
        """The KeyPath of ``text``, or None when it is not of the three forms."""
        m = PATTERN.match(text) if isinstance(text, str) else None
        if m is None:
            return None
        index = None if m.group(3) is None else int(m.group(3))
        return cls(m.group(1), m.group(2), index, bool(m.group(4)))

    @property
    def key(self) -> str:
        """``section.name`` without the element or factor."""
        return f"{self.section}.{self.name}"

    @property
    def degrees(self) -> bool:
        k = KEYS.get(self.section, {}).get(self.name)
        return bool(k is not None and k.degrees and self.index is None and not self.factor)

    def __str__(self):
        tail = f"[{self.index}]" if self.index is not None else "*" if self.factor else ""
        return self.key + tail


def get(params: Params, k: KeyPath):
    """The value of ``k`` in config units (a factor reads the whole value)."""
    v = getattr(getattr(params, k.section), k.name)
    if k.index is not None:
        return jnp.asarray(v)[k.index]
    return jnp.degrees(v) if k.degrees else v


def put(params: Params, k: KeyPath, value):
    """``params`` with ``k`` set to ``value`` (config units; a factor multiplies).

    Derived defaults and the trim are not recomputed: ``rederive`` and ``retrim``.
    """
    obj = getattr(params, k.section)
    old = getattr(obj, k.name)
    if k.factor:
        new = jnp.asarray(old) * value
    elif k.index is not None:
        new = jnp.asarray(old).at[k.index].set(value)
    else:
        new = jnp.radians(value) if k.degrees else value
    return params.replace(**{k.section: obj.replace(**{k.name: new})})


def rederive(params: Params, keys, offsets=None):
    """``params`` with the derived keys in ``keys`` computed again, in dependency order
    (MODEL.md §2); ``offsets`` {key: Δ} adds Δ to a derived value before the keys
    that depend on it are derived (how a change of a derived key itself propagates)."""
    offsets = offsets or {}
    for key in DERIVED:
        if key in keys:
            params = params.replace(**derive(params, [key]))
        if key in offsets:
            k = KeyPath.parse(key)
            assert k is not None  # a derived key is section.key
            params = put(params, k, get(params, k) + offsets[key])
    return params


def retrim(params: Params):
    """``params`` trimmed again (traceable; its derivative is implicit, ``trim.newton``)."""
    x, _, _ = trim_mod.newton(params)
    return trim_mod.with_trim(params, x)
