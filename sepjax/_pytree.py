"""Frozen dataclasses registered as JAX pytrees.

Fields whose metadata says ``static`` are pytree metadata (part of the
compiled signature: modes, array sizes); all others are data leaves.

Why not ``jax.tree_util.register_dataclass``: its unflatten calls ``__init__``,
so ``__post_init__`` would run on every rebuild inside JAX. Checked with jax
0.10: one jit, one tree_map and one vmap over such a class pass tracers,
``ShapedArray``s, ``BatchTracer``s and concrete arrays through ``__post_init__``.
Ours converts numbers to float64 and fills derived defaults there, which must
happen once, when a user constructs a value, and would fail on JAX's
placeholders; so unflattening here bypasses ``__init__`` (as equinox does),
and the registration is the few lines below.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Self, dataclass_transform

import jax


def static(default=dataclasses.MISSING):
    """A dataclass field that is pytree metadata rather than a leaf."""
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata={"static": True})
    return dataclasses.field(default=default, metadata={"static": True})


class Tree:
    """Base of the pytree dataclasses: ``replace`` (``dataclasses.replace``, so the
    new value is converted as a constructed one is)."""

    def replace(self, **changes: Any) -> Self:
        return dataclasses.replace(self, **changes)  # pyright: ignore[reportArgumentType]


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field, static))
def pytree_dataclass(cls):
    """Make ``cls`` (a subclass of ``Tree``) a frozen dataclass and register it as a pytree."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    data = tuple(f.name for f in fields if not f.metadata.get("static"))
    meta = tuple(f.name for f in fields if f.metadata.get("static"))

    def flatten(obj):
        children = [(jax.tree_util.GetAttrKey(n), getattr(obj, n)) for n in data]
        return children, tuple(getattr(obj, n) for n in meta)

    def unflatten(aux, children):
        obj = object.__new__(cls)
        for n, v in zip(data, children):
            object.__setattr__(obj, n, v)
        for n, v in zip(meta, aux):
            object.__setattr__(obj, n, v)
        return obj

    jax.tree_util.register_pytree_with_keys(cls, flatten, unflatten)
    cls.tree_unflatten = classmethod(lambda _, aux, children: unflatten(aux, children))
    return cls
