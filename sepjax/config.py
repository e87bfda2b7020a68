"""TOML configuration (MODEL.md §2, §10): load, override, validate, write back.

A config file has the sections and keys of ``SCHEMA``; every key is optional.
Angles are degrees here and radians inside the code. Errors are
``ConfigError`` (a ``ValueError``) with one line that names the key.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sepjax import __version__
from sepjax.derived import DERIVED
from sepjax.keys import BOOL, INT, LIST, NUM, PATH, STR, TRIM, Key, declared, must
from sepjax.params import (
    PER_GASKET,
    SECTIONS,
    UUV,
    Env,
    Gaskets,
    Launch,
    Params,
    Sim,
    Sub,
    Tube,
    exact_slots,
)

if TYPE_CHECKING:
    from sepjax.params import Params


def _config_keys(cls) -> dict[str, Key]:
    """The config keys of one section: its declared fields, then its extra keys."""
    out = {n: k for n, k in declared(cls) if k.config}
    return out | getattr(cls, "EXTRA_KEYS", {})


KEYS: dict[str, dict[str, Key]] = {s: _config_keys(c) for s, c in SECTIONS.items()}
# written into every config.toml; informational
KEYS["sepjax"] = {"version": Key(STR, doc="the sepjax version that wrote the file")}
SCHEMA: dict[str, dict[str, str]] = {s: {n: k.kind for n, k in t.items()} for s, t in KEYS.items()}
TRIM_KEYS = tuple(n for n, k in KEYS["uuv"].items() if k.kind == TRIM)
DEGREES = tuple(n for n, k in KEYS["uuv"].items() if k.degrees)
# Sections whose entries are not parameter keys; their own module reads them
# (``[uncertainty]``: sepjax.uncertainty). Kept as given.
FREE_TABLES = ("uncertainty", "design")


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
            raise ConfigError(must(key, v, "a finite number"))
        return float(v)
    if kind == INT and isinstance(v, int) and not isinstance(v, bool):
        return v
    if kind == INT and is_num(v):
        raise ConfigError(must(key, v, "an integer"))
    if kind == BOOL and isinstance(v, bool):
        return v
    if kind in (STR, PATH) and isinstance(v, str):
        return v
    if kind == TRIM and (is_num(v) or v == "trim"):
        return v if v == "trim" else _check_type(key, NUM, v)
    if kind == LIST and isinstance(v, list):
        if not v or not all(is_num(x) for x in v):
            raise ConfigError(must(key, v, "a non-empty list of numbers"))
        if not all(math.isfinite(x) for x in v):
            raise ConfigError(must(key, v, "a list of finite numbers"))
        return [float(x) for x in v]
    want = {
        NUM: "a number",
        INT: "an integer",
        BOOL: "true or false",
        STR: "a string",
        PATH: "a file path (string)",
        LIST: "a list of numbers",
        TRIM: 'a number or "trim"',
    }[kind]
    raise ConfigError(must(key, v, want))


def validate_tree(tree: dict) -> dict:
    """Check sections, keys and types; return a clean nested dict."""
    out: dict = {}
    if not isinstance(tree, dict):
        raise ConfigError("config: must be a table of sections")
    for section, table in tree.items():
        if section in FREE_TABLES:
            if not isinstance(table, dict):
                raise ConfigError(f"[{section}]: must be a table of keys")
            out[section] = dict(table)
            continue
        if section not in SCHEMA:
            known = [*SCHEMA, *FREE_TABLES]
            raise ConfigError(f"unknown section [{section}]{_suggest(section, known)}")
        if not isinstance(table, dict):
            raise ConfigError(f"[{section}]: must be a table of keys")
        for key, v in table.items():
            if key not in SCHEMA[section]:
                everything = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
                hint = _suggest(key, SCHEMA[section]) or _suggest(f"{section}.{key}", everything)
                raise ConfigError(f"unknown key {section}.{key}{hint}")
            kind = SCHEMA[section][key]
            if KEYS[section][key].per_gasket and isinstance(v, list):
                kind = LIST  # one value per gasket; the count and layout checks follow in Gaskets
            out.setdefault(section, {})[key] = _check_type(f"{section}.{key}", kind, v)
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
    def derived_keys(self) -> tuple[str, ...]:
        """The derived keys (derived.DERIVED) this config leaves to be derived, in order."""
        return tuple(k for k in DERIVED if self.get(*k.split(".")) is None)

    @property
    def needs_trim(self) -> bool:
        return self.get("uuv", "thrust", "trim") == "trim"

    def build(self, *, relaxed_count: bool = False):
        """The ``Params`` of these keys, untrimmed (``sepjax.case.prepare`` trims them)."""
        try:
            return self._build(relaxed_count)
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
        duration = sim.pop("duration", Sim.DEFAULT_DURATION)
        for name, value in (("duration", duration), ("dt", dt)):
            r = KEYS["sim"][name]
            assert r.range is not None  # sim.duration and sim.dt declare one
            if not r.range.holds(value):
                raise ConfigError(must(f"sim.{name}", value, r.range.describe(r.unit)))
        sim["n_steps"] = max(1, int(round(duration / dt)))
        g = v["gaskets"]
        if "count" in g:
            g["count"] = float(g["count"])
        for name in PER_GASKET:
            if isinstance(g.get(name), list):
                g[name] = tuple(g[name])
        # The keys as given are checked first, so a bad one is named before a value
        # derived from it; then the whole set, derived values included.
        return Params(
            env=Env(**v["env"]).validate(),
            uuv=UUV(**uuv).validate(),
            sub=Sub(**v["sub"]).validate(),
            tube=Tube(**v["tube"]).validate(),
            gaskets=Gaskets(relaxed=relaxed_count, **g).validate(),
            launch=Launch(**v["launch"]).validate(),
            sim=Sim(**sim).validate(),
        ).validate()


def _written(k: Key, v, count: int = 0):
    """A parameter value as the config file holds it (a per-gasket list: its
    ``count`` real gaskets)."""
    if k.per_gasket and np.ndim(v) == 1:
        return [float(c) for c in np.asarray(v)[:count]]
    if k.kind == LIST:
        return [float(c) for c in np.asarray(v)]
    if k.kind in (BOOL, STR, PATH):
        return {BOOL: bool, STR: str, PATH: str}[k.kind](v)
    x = float(np.asarray(v))
    if k.kind == INT:
        return int(round(x))
    return math.degrees(x) if k.degrees else x


def as_run(params: Params) -> dict:
    """Every key of the configuration as run, derived values and trim included;
    ``gaskets.max_count`` only where it pads the layout (otherwise it is derived
    again from the count, so a written config stays free to change the count)."""
    out: dict[str, dict] = {"sepjax": {"version": __version__}}
    for section, table in KEYS.items():
        if section == "sepjax":
            continue
        obj = getattr(params, section)
        values = {name: getattr(obj, name) for name in table}
        n_real = int(round(float(params.gaskets.count)))
        out[section] = {
            n: _written(table[n], v, n_real) for n, v in values.items() if v is not None
        }
    if params.gaskets.max_count == exact_slots(params.gaskets.count):
        del out["gaskets"]["max_count"]
    if params.gaskets.positions is not None:  # the positions replace first and spacing
        for name in ("first", "spacing"):
            out["gaskets"].pop(name, None)
    return out


def parameter_table(*, symbols: bool = False) -> str:
    """The parameter tables (markdown), one per section, from the declarations:
    the README's, or with ``symbols`` the model document's (MODEL.md §2)."""
    lines = []
    for section, table in KEYS.items():
        if section == "sepjax":
            continue
        cls = SECTIONS[section]
        head = ["key", "symbol", "meaning", "unit", "default", "source"]
        if not symbols:
            head.remove("symbol")
        lines += [
            f"#### `[{section}]` — {cls.TITLE}" if symbols else f"### `[{section}]` — {cls.TITLE}",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
        ]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for name, k in table.items():
            if k.derived:
                default = f"derived: {k.derived}"
            elif k.kind == TRIM:
                default = '`"trim"`'
            elif name in fields:
                default = _shown_default(k, fields[name].default)
            elif section == "sim" and name == "duration":
                default = f"{Sim.DEFAULT_DURATION:g}"
            else:
                default = "none"
            unit = k.unit.replace("^2", "²").replace("^3", "³")
            cells = [f"`{name}`", k.symbol or "–", k.doc, unit, default, k.source or "—"]
            if not symbols:
                cells.pop(1)
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _shown_default(k: Key, raw) -> str:
    if k.kind == STR:
        return f'`"{raw}"`'
    if k.kind == BOOL:
        return "true" if raw else "false"
    if raw is None:
        return "none"
    if k.kind == LIST:
        return "[" + ", ".join(f"{float(c):g}" for c in raw) + "]"
    v = math.degrees(raw) if k.degrees else raw
    return f"{float(v):g}"
