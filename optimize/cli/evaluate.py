"""``python -m optimize --evaluate``: J and its physical gradient at one design."""

from __future__ import annotations

import json

import numpy as np

from optimize import design as dz
from optimize import objective as ob
from sepjax.case import prepare
from sepjax.config import Config, ConfigError
from sepjax.keys import must


def parse_design(text: str | None, base) -> dz.Design:
    d = dz.of_params(base).as_dict()
    if text:
        for item in text.split(","):
            key, _, value = item.partition("=")
            key = key.strip()
            if key not in dz.NAMES:
                raise ConfigError(f"--design {key!r}: unknown; use stiffness, count, spacing")
            try:
                d[key] = float(value)
            except ValueError:
                raise ConfigError(must(f"--design {key}", value, "a number")) from None
    # float64 arrays like every built leaf (not weakly typed Python floats), so
    # --evaluate runs the library's compiled program
    return dz.Design(**{k: np.asarray(v, np.float64) for k, v in d.items()})


def run(a) -> int:
    cfg = Config.load(a.config, a.overrides)
    base, _ = prepare(cfg)
    # a float64 array like every built leaf, so the program matches the library's
    base = base.replace(gaskets=base.gaskets.replace(count_width=np.asarray(a.count_width)))
    smooth = ob.with_mode(base, "smooth")
    d = parse_design(a.design, base)
    try:
        if a.design:  # the optimiser's box (the config's own design may lie outside it)
            dz.check_inside(d, dz.Bounds.for_params(base))
        dz.apply(smooth, d).validate()
    except ValueError as e:
        raise ConfigError(f"--design: {e}") from None
    obj = ob.baseline(base, a.weight, temperature=a.temperature)
    t, g = ob.value_and_grad_jit(d, smooth, obj)
    out = {
        "objective": float(t.objective),
        "pitch_term": float(t.pitch_term),
        "load_term": float(t.load_term),
        "penalty": float(t.penalty),
        "gradient": g.as_dict(),
        "design": d.as_dict(),
        "weight": a.weight,
    }
    if a.json:
        print(json.dumps(out))
    else:
        print(
            f"J = {out['objective']:.6g}  (pitch term {out['pitch_term']:.6g}, "
            f"load term {out['load_term']:.6g}, penalty {out['penalty']:.3g})"
        )
        units = {"stiffness": "1/(N/m)", "count": "per gasket", "spacing": "1/m"}
        for k, v in out["gradient"].items():
            print(f"  dJ/d{k:<9s} = {v: .6g} {units[k]}")
    return 0
