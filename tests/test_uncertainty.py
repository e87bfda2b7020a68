"""sepjax.uncertainty: the [uncertainty] table, its draws and their application."""

import jax
import numpy as np
import pytest
from conftest import SHORT

from sepjax import keypath
from sepjax import uncertainty as un
from sepjax.case import prepare
from sepjax.config import Config, ConfigError
from sepjax.keypath import KeyPath

TABLE = {
    "seed": 3,
    "samples": 16,
    "uuv": {"speed": "uniform:0.5:2.0", "pitch": "normal:10:2:6:14"},  # TOML's dotted keys
    "gaskets.stiffness": "relative_normal:0:0.1",
    "launch.force": "relative_uniform:-0.05:0.05",
}


def test_parse_reads_dotted_and_quoted_keys_and_settings():
    u = un.parse(TABLE)
    assert (u.seed, u.samples) == (3, 16)
    assert set(u.keys) == {"uuv.speed", "uuv.pitch", "gaskets.stiffness", "launch.force"}
    pitch = next(d for d in u.distributions if str(d.path) == "uuv.pitch")
    assert (pitch.kind, pitch.a, pitch.b, pitch.low, pitch.high) == ("normal", 10, 2, 6, 14)


@pytest.mark.parametrize(
    "table, words",
    [
        ({"uuv.speed": "triangular:0:1"}, "distribution 'triangular'"),
        ({"uuv.speed": "uniform:2:1"}, "low <= high"),
        ({"uuv.speed": "normal:1:-1"}, "std >= 0"),
        ({"uuv.speed": 3.0}, "must be a string"),
        ({"sim.dt": "uniform:1e-4:2e-4"}, "real-valued key of [env]"),
        ({"gaskets.spacing": "uniform:0.1:0.2"}, "derived key"),
        ({"gaskets.count": "uniform:2:4"}, "real-valued key"),
        ({"uuv.cl[0]": "uniform:0:1"}, "section.key"),
        ({"seed": -1}, "integer >= 0"),
        ({"samples": 0}, "integer >= 1"),
    ],
)
def test_bad_entries_fail_with_one_line_naming_them(table, words):
    with pytest.raises(ConfigError) as e:
        un.parse(table)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_config_keeps_the_table_and_suggests_it():
    cfg = Config({"uncertainty": TABLE})
    assert un.of_config(cfg).samples == 16 and un.of_config(Config()) is None
    with pytest.raises(ConfigError, match="did you mean 'uncertainty'"):
        Config({"uncertanity": {}})


def test_draws_repeat_with_the_seed_and_respect_shapes_and_bounds():
    u = un.parse(TABLE)
    a, b = un.draw(u, 40), un.draw(u, 40)
    assert all(np.array_equal(a[k], b[k]) for k in a)  # common random numbers
    c = un.draw(u, 40, seed=4)
    assert not np.array_equal(a["uuv.speed"], c["uuv.speed"])
    assert a["gaskets.stiffness"].shape == (16, 40) and a["uuv.speed"].shape == (16,)
    big = un.draw(u, 40, samples=4000)
    assert big["uuv.pitch"].min() >= 6 and big["uuv.pitch"].max() <= 14
    assert 0.5 <= big["uuv.speed"].min() and big["uuv.speed"].max() <= 2.0
    assert abs(np.std(big["gaskets.stiffness"]) - 0.1) < 0.005


@pytest.mark.slow
def test_apply_sets_scales_and_retrims_like_a_config_file():
    """A condition applied to traced params equals the config with those values."""
    cfg = Config.load(None, list(SHORT))
    base, _ = prepare(cfg)
    u = un.parse(
        {
            "uuv.speed": "uniform:0.5:2.0",
            "launch.force": "relative_uniform:-0.1:0.1",
            "uuv.pitch": "normal:10:2",
        }
    )
    row = {"uuv.speed": 1.7, "launch.force": 0.05, "uuv.pitch": 12.5}
    derived = ("tube.length", "gaskets.spacing", "uuv.volume")
    got = jax.jit(lambda p, r: un.apply(p, u, r, derived, True))(base, row)
    want, _ = prepare(
        cfg.with_values(uuv={"speed": 1.7, "pitch": 12.5}, launch={"force": 145600.0 * 1.05})
    )
    for key in (
        "uuv.speed",
        "uuv.pitch",
        "launch.force",
        "uuv.thrust",
        "uuv.alpha",
        "uuv.elevator_moment",
    ):
        k = KeyPath.parse(key)
        assert float(keypath.get(got, k)) == pytest.approx(float(keypath.get(want, k)), rel=1e-10)


def test_per_gasket_tolerance_gives_each_slot_its_stiffness():
    base, _ = prepare(Config.load(None, list(SHORT)))
    u = un.parse({"gaskets.stiffness": "relative_normal:0:0.1"})
    rows = un.draw(u, base.gaskets.max_count, samples=3)
    q = un.batched(base, u, rows, (), False)
    k = np.asarray(q.gaskets.stiffness)
    assert k.shape == (3, base.gaskets.max_count)
    np.testing.assert_allclose(k, float(base.gaskets.stiffness) * (1 + rows["gaskets.stiffness"]))
