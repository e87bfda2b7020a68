"""Frozen dataclasses registered as JAX pytrees.

Fields marked ``static()`` are pytree metadata (part of the compiled
signature: modes, array sizes); all others are data leaves. Unflattening
bypasses ``__init__`` so validation in ``__post_init__`` runs only when a
user constructs an object, never on tracers inside jit or vmap.
"""

from __future__ import annotations

import dataclasses

import jax


def static(default=dataclasses.MISSING):
    """A dataclass field that is pytree metadata rather than a leaf."""
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata={"static": True})
    return dataclasses.field(default=default, metadata={"static": True})


def pytree_dataclass(cls):
    """Make ``cls`` a frozen dataclass and register it as a pytree."""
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
    cls.replace = lambda self, **kw: dataclasses.replace(self, **kw)
    return cls
