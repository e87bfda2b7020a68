"""The derived defaults (MODEL.md §2): keys a config may leave out, computed from
the others, in forward (traceable) or concrete form."""

from __future__ import annotations

from typing import TYPE_CHECKING

import jax.numpy as jnp
import numpy as np

if TYPE_CHECKING:
    from sepjax.params import Params

# Each derived default and the keys it follows (``derive``), in dependency order.
DERIVED_FROM = {
    "tube.length": ("sub.tail_length", "sub.head_length"),
    "gaskets.spacing": ("tube.length", "gaskets.first", "gaskets.count"),
    "uuv.volume": ("uuv.mass", "sub.mass", "sub.volume", "env.rho"),
}
DERIVED = tuple(DERIVED_FROM)


def get_key(params: Params, key: str):
    """The value of ``section.key`` in ``params``."""
    section, name = key.split(".")
    return getattr(getattr(params, section), name)


def derive(params: Params, keys, *, concrete: bool = False) -> dict:
    """The sections of ``params`` with the derived defaults in ``keys`` recomputed.

    Traceable; returns ``{section: dataclass}`` for ``params.replace(**...)``.

    * tube.length = l_s1 + l_s2 (the nose flush with the exit);
    * gaskets.spacing = (L_la − 2 x_1)/(⌈n⌉ − 1) (evenly spread);
    * uuv.volume: the composite neutrally buoyant before launch,
      (m_u + m_s)/ρ − V_s with a flooded tube, (m_u + m_s)/ρ with a dry one, 0 when ρ = 0.
    """
    xp = np if concrete else jnp
    f = (lambda v: np.asarray(v, np.float64)) if concrete else (lambda v: v)
    s, t, g, u, rho = params.sub, params.tube, params.gaskets, params.uuv, params.env.rho
    out = {}
    if "tube.length" in keys:
        t = out["tube"] = t.replace(length=f(s.tail_length + s.head_length))
    if "gaskets.spacing" in keys:
        spacing = (t.length - 2 * g.first) / (xp.ceil(g.count) - 1)
        out["gaskets"] = g.replace(spacing=f(spacing))
    if "uuv.volume" in keys:
        safe = xp.where(rho == 0, 1.0, rho)
        wet = s.volume if t.flooded else 0.0
        out["uuv"] = u.replace(volume=f(xp.where(rho == 0, 0.0, (u.mass + s.mass) / safe - wet)))
    return out
