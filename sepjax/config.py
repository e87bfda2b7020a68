"""TOML configuration (MODEL.md §2, §10): load, override, validate, write back.

A config file has the sections and keys of ``SCHEMA``; every key is optional.
Angles are degrees here and radians inside the code. Errors are
``ConfigError`` (a ``ValueError``) with one line that names the key.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path

import numpy as np

from sepjax import __version__
from sepjax.params import UUV, Env, Gaskets, Launch, Params, Sim, Sub, Tube

NUM, INT, BOOL, STR, LIST, TRIM, PATH = (
    "number",
    "integer",
    "boolean",
    "string",
    "list",
    "trim",
    "path",
)

SCHEMA: dict[str, dict[str, str]] = {
    "env": {"rho": NUM, "g": NUM},
    "uuv": {
        "mass": NUM, "inertia": NUM, "volume": NUM, "ref_area": NUM, "ref_length": NUM,
        "speed": NUM, "pitch": NUM, "alpha": TRIM, "thrust": TRIM, "elevator_moment": TRIM,
        "cl": LIST, "cd": LIST, "cm": LIST, "cmq": NUM, "added_mass": LIST,
    },
    "sub": {
        "mass": NUM, "inertia": NUM, "radius": NUM, "tail_length": NUM, "head_length": NUM,
        "crossflow_cd": NUM, "axial_cd": NUM, "nose_lift_slope": NUM, "fin_area": NUM,
        "fin_lift_slope": NUM, "normal_coefficient_table": PATH, "added_mass": BOOL,
    },
    "tube": {"x": NUM, "y": NUM, "radius": NUM, "length": NUM, "flooded": BOOL},
    "gaskets": {
        "count": INT, "max_count": INT, "stiffness": NUM, "first": NUM, "spacing": NUM,
        "preload": NUM,
    },
    "launch": {"force": NUM, "duration": NUM, "time": NUM},
    "sim": {
        "dt": NUM, "duration": NUM, "save_every": INT, "contact": STR, "eps_compression": NUM,
        "eps_station": NUM, "quadrature_nodes": INT,
    },
    "sepjax": {"version": STR},  # written into every config.toml; informational
}  # fmt: skip

TRIM_KEYS = ("alpha", "thrust", "elevator_moment")
DEGREES = ("pitch", "alpha")
DEFAULT_DURATION = 2.0


class ConfigError(ValueError):
    """A bad configuration; the message is one line naming the key."""


def _suggest(word: str, options) -> str:
    close = difflib.get_close_matches(word, list(options), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_type(key: str, kind: str, v):
    def is_num(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    if kind == NUM and is_num(v):
        if not math.isfinite(v):
            raise ConfigError(f"{key} = {v}: must be a finite number")
        return float(v)
    if kind == INT and isinstance(v, int) and not isinstance(v, bool):
        return v
    if kind == INT and is_num(v):
        raise ConfigError(f"{key} = {v!r}: must be an integer")
    if kind == BOOL and isinstance(v, bool):
        return v
    if kind in (STR, PATH) and isinstance(v, str):
        return v
    if kind == TRIM and (is_num(v) or v == "trim"):
        return v if v == "trim" else _check_type(key, NUM, v)
    if kind == LIST and isinstance(v, list):
        if not v or not all(is_num(x) for x in v):
            raise ConfigError(f"{key} = {v!r}: must be a non-empty list of numbers")
        if not all(math.isfinite(x) for x in v):
            raise ConfigError(f"{key} = {v!r}: must hold finite numbers")
        return [float(x) for x in v]
    want = {NUM: "a number", INT: "an integer", BOOL: "true or false", STR: "a string",
            PATH: "a file path (string)", LIST: "a list of numbers",
            TRIM: "a number or \"trim\""}[kind]  # fmt: skip
    raise ConfigError(f"{key} = {v!r}: must be {want}")


def validate_tree(tree: dict) -> dict:
    """Check sections, keys and types; return a clean nested dict."""
    out: dict = {}
    if not isinstance(tree, dict):
        raise ConfigError("config: must be a table of sections")
    for section, table in tree.items():
        if section not in SCHEMA:
            raise ConfigError(f"unknown section [{section}]{_suggest(section, SCHEMA)}")
        if not isinstance(table, dict):
            raise ConfigError(f"[{section}]: must be a table of keys")
        for key, v in table.items():
            if key not in SCHEMA[section]:
                everything = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
                hint = _suggest(key, SCHEMA[section]) or _suggest(f"{section}.{key}", everything)
                raise ConfigError(f"unknown key {section}.{key}{hint}")
            out.setdefault(section, {})[key] = _check_type(
                f"{section}.{key}", SCHEMA[section][key], v
            )
    trims = {k: out.get("uuv", {}).get(k, "trim") == "trim" for k in TRIM_KEYS}
    if len(set(trims.values())) > 1:
        raise ConfigError(
            'uuv.alpha, uuv.thrust, uuv.elevator_moment: must be all three "trim" (the default) '
            f"or all three numbers; trim is set for {[k for k, t in trims.items() if t]} only"
        )
    return out


def parse_override(text: str) -> tuple[str, str, object]:
    """``section.key=value`` with the value read as TOML, else as a plain string."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ConfigError(f"--set {text!r}: must be section.key=value")
    path, raw = text.split("=", 1)
    section, key = path.strip().split(".", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return section, key, value


def read_toml(path: Path, what: str) -> dict:
    """The TOML tree of ``path``; ConfigError (one line) if it is missing or not TOML."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such {what}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None


class Config:
    """A validated configuration: the keys given, and where relative paths start."""

    def __init__(self, values: dict | None = None, base_dir: Path | str = "."):
        self.values = validate_tree(values or {})
        self.base_dir = Path(base_dir)

    @classmethod
    def load(cls, path=None, overrides=()) -> Config:
        """Read ``path`` (None: all defaults) and apply ``section.key=value`` overrides."""
        tree: dict = {}
        base = Path(".")
        if path is not None:
            path = Path(path)
            tree = read_toml(path, "config file")
            base = path.parent
        for text in overrides:
            section, key, value = parse_override(text)
            tree.setdefault(section, {})[key] = value
        return cls(tree, base)

    def with_values(self, **sections) -> Config:
        """A copy with ``section={key: value}`` entries replaced."""
        tree = {s: dict(t) for s, t in self.values.items()}
        for s, table in sections.items():
            tree.setdefault(s, {}).update(table)
        return Config(tree, self.base_dir)

    def get(self, section, key, default=None):
        return self.values.get(section, {}).get(key, default)

    @property
    def needs_trim(self) -> bool:
        return self.get("uuv", "thrust", "trim") == "trim"

    def params(self, *, relaxed_count: bool = False):
        """Build ``Params`` (solving the trim when asked); returns (params, trim or None)."""
        from sepjax import trim as trim_mod

        try:
            params = self._build(relaxed_count)
            if not self.needs_trim:
                return params, None
            return trim_mod.apply(params)
        except ConfigError:
            raise
        except ValueError as e:
            raise ConfigError(str(e)) from None

    def _build(self, relaxed_count):
        v = {s: dict(self.values.get(s, {})) for s in SCHEMA}
        table = v["sub"].pop("normal_coefficient_table", None)
        if table is not None:
            from sepjax.hydro import CnTable

            path = Path(table)
            if not path.is_absolute():
                path = self.base_dir / path
            try:
                v["sub"]["cn_table"] = CnTable.load(path)
            except ValueError as e:
                raise ConfigError(f"sub.normal_coefficient_table: {e}") from None
        uuv = v["uuv"]
        for k in TRIM_KEYS:
            if uuv.get(k) == "trim":
                uuv[k] = 0.0
        for k in DEGREES:
            if k in uuv:
                uuv[k] = math.radians(uuv[k])
        for k in ("cl", "cd", "cm", "added_mass"):
            if k in uuv:
                uuv[k] = tuple(uuv[k])
        sim = v["sim"]
        dt = sim.get("dt", Sim.dt)
        duration = sim.pop("duration", DEFAULT_DURATION)
        if not duration > 0:
            raise ConfigError(f"sim.duration = {duration!r}: must be > 0 s")
        if not dt > 0:
            raise ConfigError(f"sim.dt = {dt!r}: must be > 0 s")
        sim["n_steps"] = max(1, int(round(duration / dt)))
        g = v["gaskets"]
        if "count" in g:
            g["count"] = float(g["count"])
        return Params(
            env=Env(**v["env"]), uuv=UUV(**uuv), sub=Sub(**v["sub"]), tube=Tube(**v["tube"]),
            gaskets=Gaskets(relaxed=relaxed_count, **g), launch=Launch(**v["launch"]),
            sim=Sim(**sim),
        )  # fmt: skip


def as_run(params, trim=None) -> dict:
    """Every key of the configuration as run, derived values and trim included."""

    def num(x):
        return float(np.asarray(x))

    u, s, t, g, la, sim, e = (params.uuv, params.sub, params.tube, params.gaskets,
                              params.launch, params.sim, params.env)  # fmt: skip
    return {
        "sepjax": {"version": __version__},
        "env": {"rho": num(e.rho), "g": num(e.g)},
        "uuv": {
            "mass": num(u.mass), "inertia": num(u.inertia), "volume": num(u.volume),
            "ref_area": num(u.ref_area), "ref_length": num(u.ref_length), "speed": num(u.speed),
            "pitch": math.degrees(num(u.pitch)), "alpha": math.degrees(num(u.alpha)),
            "thrust": num(u.thrust), "elevator_moment": num(u.elevator_moment),
            "cl": [float(c) for c in u.cl], "cd": [float(c) for c in u.cd],
            "cm": [float(c) for c in u.cm], "cmq": num(u.cmq),
            "added_mass": [float(c) for c in u.added_mass],
        },
        "sub": {
            "mass": num(s.mass), "inertia": num(s.inertia), "radius": num(s.radius),
            "tail_length": num(s.tail_length), "head_length": num(s.head_length),
            "crossflow_cd": num(s.crossflow_cd), "axial_cd": num(s.axial_cd),
            "nose_lift_slope": num(s.nose_lift_slope), "fin_area": num(s.fin_area),
            "fin_lift_slope": num(s.fin_lift_slope),
            "added_mass": bool(s.added_mass),
            # an absolute path, so the written config finds the table from anywhere
            **({"normal_coefficient_table": s.cn_table.source} if s.cn_table is not None else {}),
        },
        "tube": {"x": num(t.x), "y": num(t.y), "radius": num(t.radius), "length": num(t.length),
                 "flooded": bool(t.flooded)},
        "gaskets": {
            "count": int(round(num(g.count))), "max_count": int(g.max_count),
            "stiffness": num(g.stiffness), "first": num(g.first), "spacing": num(g.spacing),
            "preload": num(g.preload),
        },
        "launch": {"force": num(la.force), "duration": num(la.duration), "time": num(la.time)},
        "sim": {
            "dt": num(sim.dt), "duration": num(sim.duration), "save_every": int(sim.save_every),
            "contact": sim.contact, "eps_compression": num(sim.eps_compression),
            "eps_station": num(sim.eps_station), "quadrature_nodes": int(sim.quadrature_nodes),
        },
    }  # fmt: skip
