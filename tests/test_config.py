"""Config loading, overrides, validation messages, and the as-run round trip."""

import tomllib

import numpy as np
import pytest
import tomli_w

from sepjax.case import prepare
from sepjax.config import Config, ConfigError, as_run, parse_override


def error(*overrides, text=None):
    with pytest.raises(ConfigError) as e:
        if text is not None:
            prepare(Config(tomllib.loads(text)))
        else:
            prepare(Config.load(None, list(overrides)))
    msg = str(e.value)
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize(
    "override, needle",
    [
        ("gaskets.stifness=1e5", "unknown key gaskets.stifness (did you mean 'stiffness'?)"),
        ("uuv.mass=-5", "uuv.mass = -5.0: must be > 0 kg"),
        ("gaskets.stiffness=0", "gaskets.stiffness = 0.0: must be > 0 N/m"),
        ("gaskets.count=1", "gaskets.count = 1.0: must be >= 2"),
        ("gaskets.max_count=10", "gaskets.count = 20.0: must be <= gaskets.max_count = 10"),
        ("gaskets.spacing=0.3", "every gasket sits inside the tube"),
        (
            "sub.radius=0.33",
            "sub.radius = 0.33 m and tube.radius = 0.324642 m: the sub-vehicle "
            "must be narrower than the tube (sub.radius < tube.radius)",
        ),
        ("tube.radius=0.30", "sub.radius = 0.304642 m and tube.radius = 0.3 m"),
        ('uuv.mass="heavy"', "uuv.mass = 'heavy': must be a number"),
        ("gaskets.count=2.5", "gaskets.count = 2.5: must be an integer"),
        ('sim.contact="soft"', "sim.contact = 'soft': must be 'smooth' or 'hard'"),
        ("uuv.thrust=40", 'all three "trim"'),
        ("uuv.cl=[]", "uuv.cl = []: must be a non-empty list of numbers"),
        ("launch.time=3.0", "launch.time = 3.0: must be < sim.duration = 2 s"),
        ("uuv.mass=nan", "uuv.mass = nan: must be a finite number"),
        ("gaskets.stiffness=inf", "gaskets.stiffness = inf: must be a finite number"),
        ("sub.mass=0", "sub.mass = 0.0: must be > 0 kg"),
        ("uuv.inertia=0", "uuv.inertia = 0.0: must be > 0 kg m^2"),
        ("sub.inertia=-1", "sub.inertia = -1.0: must be > 0 kg m^2"),
        ("sub.radius=0", "sub.radius = 0.0: must be > 0 m"),
        ("tube.radius=-0.1", "tube.radius = -0.1: must be > 0 m"),
        ("sub.tail_length=0", "sub.tail_length = 0.0: must be > 0 m"),
        ("sub.head_length=-1", "sub.head_length = -1.0: must be > 0 m"),
        ("tube.length=0", "tube.length = 0.0: must be > 0 m"),
        ("sim.dt=0", "sim.dt = 0.0: must be > 0 s"),
        ("sim.duration=-2", "sim.duration = -2.0: must be > 0 s"),
        ("gaskets.spacing=0", "gaskets.spacing = 0.0: must be > 0 m"),
        ("gaskets.first=3.6", "gaskets.first = 3.6: must be < tube.length = 2.8266 m"),
        ("gaskets.preload=-1e-3", "gaskets.preload = -0.001: must be >= 0 m"),
        ("gaskets.preload=0.4", "gaskets.preload = 0.4: must be < tube.radius = 0.324642 m"),
        ("env.rho=-1", "env.rho = -1.0: must be >= 0 kg/m^3"),
        ("launch.time=-0.1", "launch.time = -0.1: must be >= 0 s"),
        ("launch.duration=0", "launch.duration = 0.0: must be > 0 s"),
        ('uuv.cd=["a"]', "uuv.cd = ['a']: must be a non-empty list of numbers"),
        ("uuv.cm=[1, nan]", "uuv.cm = [1.0, nan]: must be a list of finite numbers"),
        ("sim.save_every=0", "sim.save_every = 0: must be an integer >= 1"),
        ("gaskets.max_count=1", "gaskets.max_count = 1: must be an integer >= 2"),
    ],
)
def test_bad_values_give_one_line_naming_the_key(override, needle):
    assert needle in error(override)


def test_unknown_section_suggests_the_nearest():
    assert "unknown section [gasket] (did you mean 'gaskets'?)" in error(text="[gasket]\ncount = 3")


def test_override_values_are_toml_else_strings():
    assert parse_override("gaskets.count=12") == ("gaskets", "count", 12)
    assert parse_override("sim.contact=hard") == ("sim", "contact", "hard")
    assert parse_override("uuv.cl=[0, 2]") == ("uuv", "cl", [0, 2])


@pytest.mark.slow
def test_derived_defaults_follow_the_other_values():
    p, _ = prepare(Config.load(None, ["gaskets.count=10", "sub.head_length=2.0"]))
    assert float(p.tube.length) == pytest.approx(0.8866 + 2.0)
    assert float(p.gaskets.spacing) == pytest.approx((0.8866 + 2.0 - 0.2) / 9)
    dry, _ = prepare(Config.load(None, ["tube.flooded=false"]))
    assert float(dry.uuv.volume) == pytest.approx((5975 + 1195) / 1025)


def test_config_as_run_reloads_to_the_same_parameters(tmp_path):
    p, trim = prepare(Config.load(None, ["gaskets.count=14", "uuv.speed=1.5"]))
    path = tmp_path / "config.toml"
    path.write_text(tomli_w.dumps(as_run(p)))
    q, again = prepare(Config.load(path))
    assert again is None  # the trim was written as numbers
    import jax

    # Angles travel in degrees, so they may come back one rounding (1e-16) apart.
    for a, b in zip(jax.tree_util.tree_leaves(p), jax.tree_util.tree_leaves(q)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-15, atol=1e-30)


def test_schema_validation_and_as_run_come_from_one_declaration_per_key():
    import dataclasses

    from sepjax.config import KEYS, SCHEMA
    from sepjax.params import SECTIONS

    for section, cls in SECTIONS.items():
        fields = {f.name: f for f in dataclasses.fields(cls)}
        config_fields = [n for n, f in fields.items() if f.metadata["key"].config]
        # every declared config field is a config key of that kind, and nothing else is
        assert list(SCHEMA[section])[: len(config_fields)] == config_fields
        extra = set(SCHEMA[section]) - set(config_fields)
        assert extra == set(getattr(cls, "EXTRA_KEYS", {}))
    written = as_run(prepare(Config.load(None))[0])
    # every key but the table path, the slot count where it is the count's own, and the
    # graded layout's and the shaped launch's optional lists where they are not given
    unset = {"normal_coefficient_table", "max_count", "stiffness_right", "positions"}
    unset |= {"times", "forces"}
    assert {s: set(t) for s, t in written.items()} == {s: set(t) - unset for s, t in SCHEMA.items()}
    padded = as_run(prepare(Config.load(None, ["gaskets.max_count=40"]))[0])
    assert padded["gaskets"]["max_count"] == 40
    # a range declared once gives the message
    k = KEYS["uuv"]["pitch"]
    assert error("uuv.pitch=95") == f"uuv.pitch = 95.0: must be {k.range.describe(k.unit)}"
    assert k.range.describe(k.unit) == "in (-90, 90) deg"


def test_the_readme_parameter_tables_are_the_generated_ones():
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parent.parent / "tools" / "parameter_table.py"
    r = subprocess.run([sys.executable, str(tool), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout
