"""keypath: a config key as an address into Params, in config units."""

import numpy as np
import pytest
from conftest import make_params

from sepjax import keypath as kp


@pytest.mark.parametrize(
    "text, parts",
    [
        ("uuv.speed", ("uuv", "speed", None, False)),
        ("uuv.cd[2]", ("uuv", "cd", 2, False)),
        ("gaskets.stiffness*", ("gaskets", "stiffness", None, True)),
    ],
)
def test_the_three_forms_parse_and_print_back(text, parts):
    k = kp.KeyPath.parse(text)
    assert (k.section, k.name, k.index, k.factor) == parts and str(k) == text
    assert k.key == text.split("[")[0].rstrip("*")


@pytest.mark.parametrize("text", ["speed", "uuv.speed[x]", "uuv.speed**", "a.b.c", 3.0, None])
def test_anything_else_is_not_a_key_path(text):
    assert kp.KeyPath.parse(text) is None


def test_get_and_put_work_in_config_units_and_a_factor_multiplies():
    p = make_params()
    pitch = kp.KeyPath.parse("uuv.pitch")
    assert pitch.degrees
    assert float(kp.get(p, pitch)) == pytest.approx(np.degrees(float(p.uuv.pitch)), rel=1e-15)
    q = kp.put(p, pitch, 2.5)  # degrees in, radians inside
    assert float(q.uuv.pitch) == pytest.approx(np.radians(2.5), rel=1e-15)
    k = kp.KeyPath.parse("gaskets.stiffness*")
    assert not k.degrees
    doubled = kp.put(p, k, 2.0)
    np.testing.assert_array_equal(
        np.asarray(doubled.gaskets.stiffness), 2.0 * np.asarray(p.gaskets.stiffness)
    )
    e = kp.KeyPath.parse("uuv.cd[2]")
    assert not e.degrees
    moved = kp.put(p, e, 0.5)
    assert float(kp.get(moved, e)) == 0.5
    np.testing.assert_array_equal(np.asarray(moved.uuv.cd)[:2], np.asarray(p.uuv.cd)[:2])


def test_rederive_follows_a_changed_key_and_an_offset_on_a_derived_one():
    p = make_params()
    tail = kp.KeyPath.parse("sub.tail_length")
    q = kp.rederive(kp.put(p, tail, float(p.sub.tail_length) + 0.1), ["tube.length"])
    assert float(q.tube.length) == pytest.approx(float(p.tube.length) + 0.1, rel=1e-14)
    assert float(q.gaskets.spacing) == float(p.gaskets.spacing)  # not asked for
    # an offset on the tube length reaches the spacing derived from it
    r = kp.rederive(p, ["tube.length", "gaskets.spacing"], offsets={"tube.length": 0.19})
    n = float(p.gaskets.count)
    expected = float(p.gaskets.spacing) + 0.19 / (n - 1)
    assert float(r.gaskets.spacing) == pytest.approx(expected, rel=1e-12)
