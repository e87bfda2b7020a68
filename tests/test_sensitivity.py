"""sepjax.commands.sensitivity: forward-mode derivatives of every metric against central finite
differences of configs built from scratch (derived keys and trim redone by the config path)."""

import json

import jax
import numpy as np
import pytest
from conftest import SHORT, make_params

from sepjax import batch
from sepjax import metrics as mx
from sepjax.case import prepare
from sepjax.commands import sensitivity
from sepjax.config import KEYS, Config
from sepjax.integrate import rollout

pytestmark = pytest.mark.xdist_group("sensitivity")


@pytest.fixture(scope="module")
def result():
    return sensitivity.run(Config.load(None, list(SHORT)))


def _config_with(cfg, p, value):
    """The config with ``p`` set to ``value`` the way a user would write it."""
    section, name = p.path.section, p.path.name
    if p.path.index is not None:
        base = prepare(cfg)[0]
        v = list(np.asarray(getattr(getattr(base, section), name), np.float64))
        v[p.path.index] = value
        value = [float(x) for x in v]
    return cfg.with_values(**{section: {name: float(value) if np.ndim(value) == 0 else value}})


def _inside(p, value):
    """Whether the key's declared range admits ``value``."""
    r = KEYS[p.path.section][p.path.name].range
    return r is None or r.holds(value)


@pytest.mark.slow
def test_every_derivative_matches_central_differences_of_rebuilt_configs(result):
    """Central differences, or second-order one-sided ones for a key on the edge of its
    range (fin_area = 0): (4 f(p + h) − f(p + 2h) − 3 f(p)) / 2h."""
    cfg = Config.load(None, [*SHORT, 'sim.contact="smooth"'])
    plist = result.parameters
    steps = [1e-6 * (abs(p.value) if p.value != 0 else 1.0) for p in plist]
    central = [_inside(p, p.value - h) for p, h in zip(plist, steps)]
    offsets = [(1, -1) if c else (1, 2) for c in central]
    runs = [prepare(cfg)[0]] + [
        prepare(_config_with(cfg, p, p.value + o * h))[0]
        for p, h, pair in zip(plist, steps, offsets)
        for o in pair
    ]
    m = jax.jit(jax.vmap(lambda q: rollout(q).metrics))(batch.stack(runs))
    values = np.stack([np.asarray(mx.SCALAR_OF[k](m)) for k in mx.SCALARS])  # (M, 1 + 2P)
    assert np.all(mx.status(m) == mx.OK)
    f0, a, b = values[:, :1], values[:, 1::2], values[:, 2::2]
    h = np.array(steps)
    fd = np.where(central, (a - b) / (2 * h), (4 * a - b - 3 * f0) / (2 * h))
    ad = np.array(
        [[result.record["derivative"][k][str(p.path)] for p in plist] for k in mx.SCALARS]
    )
    # Each derivative within 1e-3 of its own size, or of the row's largest term
    # (a change of one unit range of every key) where the derivative itself is ~0.
    span = np.array([abs(p.value) if p.value != 0 else 1.0 for p in plist])
    row = np.max(np.abs(fd * span), axis=1, keepdims=True) / span
    err = np.abs(ad - fd) / np.maximum(np.abs(fd), 1e-6 * row)
    worst = np.unravel_index(np.argmax(err), err.shape)
    assert err.max() < 1e-3, (mx.SCALARS[worst[0]], str(plist[worst[1]].path), err.max())
    assert len(plist) >= 35  # every numeric key of the launch, list elements included


@pytest.mark.slow
def test_keys_derived_and_trimmed_are_covered(result):
    p = result.record["parameters"]
    assert p["tube.length"]["derived"] and p["gaskets.spacing"]["derived"]
    assert "uuv.thrust" not in p and "sim.dt" not in p  # trim outputs, numerics
    assert p["uuv.pitch"]["kind"] == sensitivity.PER_UNIT  # an angle: per degree
    assert p["uuv.cl[0]"]["kind"] == sensitivity.PER_UNIT  # zero: per unit
    assert p["gaskets.stiffness"]["kind"] == sensitivity.ELASTICITY


@pytest.mark.slow
def test_derived_keys_are_ranked_apart_from_the_keys_a_user_sets(result):
    derived = {"tube.length", "gaskets.spacing", "uuv.volume"}
    for m in mx.SCALARS:
        set_keys = [label for label, _ in sensitivity.top(result, m, 1000)]
        apart = [
            label.split("\n")[0] for label, _ in sensitivity.top(result, m, 1000, derived=True)
        ]
        assert not derived & set(set_keys) and set(apart) <= derived, m
    p = result.record["parameters"]["tube.length"]
    assert p["derived"] and p["derived_from"] == ["sub.tail_length", "sub.head_length"]
    assert sensitivity.top(result, "pitch_sub_deg", 3, derived=True)[0][0].startswith(
        "uuv.volume\n(derived from uuv.mass"
    )


@pytest.mark.slow
def test_elasticity_is_the_scaled_derivative(result):
    k, m = "gaskets.stiffness", "peak_load_N"
    v, d = result.record["parameters"][k]["value"], result.record["derivative"][m][k]
    assert result.record["elasticity"][m][k] == pytest.approx(
        d * v / result.record["metrics"][m]["value"]
    )
    a = "uuv.pitch"
    assert result.record["elasticity"][m][a] == pytest.approx(
        result.record["derivative"][m][a] / result.record["metrics"][m]["value"]
    )


@pytest.mark.slow
def test_cli_writes_csv_json_and_one_tornado_per_metric(tmp_path, capsys):
    from sepjax.commands.cli import main

    out = tmp_path / "s"
    args = ["sensitivity", *sum((["--set", s] for s in SHORT), []), "--out", str(out), "--json"]
    assert main(args) == 0
    captured = capsys.readouterr()
    printed, printed_err = json.loads(captured.out), captured.err
    written = json.loads((out / "sensitivity.json").read_text())
    assert printed["elasticity"] == written["elasticity"]
    rows = (out / "sensitivity.csv").read_text().splitlines()
    assert rows[0].split(",")[:4] == ["metric", "unit", "value", "hard_value"]
    assert rows[2].startswith("derived_from,") and len(rows) == 3 + len(mx.SCALARS)
    # each metric's hard-contact value, beside the smooth one, is a hard simulate's
    from sepjax.integrate import simulate

    hard = simulate(make_params(*SHORT)).metrics  # hard contact, the default
    for k in mx.SCALARS:
        info = written["metrics"][k]
        assert info["hard_value"] == pytest.approx(float(mx.SCALAR_OF[k](hard)), rel=1e-12), k
        assert info["smooth_vs_hard"] == pytest.approx(
            (info["value"] - info["hard_value"]) / abs(info["hard_value"]), rel=1e-9
        )
    # smooth contact reads the right wall's total variation 24 % low: the CLI says so
    assert any("load_fluctuation_N: smooth" in x for x in printed_err.splitlines())
    import matplotlib.image as mpimg

    for k in mx.SCALARS:
        img = mpimg.imread(out / f"tornado_{k}.png")
        assert img.shape[0] > 100 and np.ptp(img[..., :3]) > 0.5  # drawn, not blank
