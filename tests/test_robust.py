"""optimize.robust: risk measures of J over sampled conditions, and the robust design."""

import json

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT

from optimize import design as dz
from optimize import loop, robust
from optimize import objective as ob
from sepjax import uncertainty as un
from sepjax.case import prepare
from sepjax.config import Config, ConfigError

# With the optimiser tests that share its compiled step on the short case.
pytestmark = pytest.mark.xdist_group("w05")


@pytest.mark.slow
def test_cvar_at_level_zero_is_the_mean_and_at_09_the_mean_of_the_worst_tenth():
    j = jnp.asarray(np.random.default_rng(0).normal(size=40))
    assert float(robust.cvar(j, 0.0)) == pytest.approx(float(jnp.mean(j)), abs=1e-14)
    worst4 = np.sort(np.asarray(j))[-4:]
    assert float(robust.cvar(j, 0.9)) == pytest.approx(worst4.mean(), abs=1e-14)
    # a fractional count weights the next value by its fraction: (1 - 0.95)·30 = 1.5
    j30 = j[:30]
    top = np.sort(np.asarray(j30))[::-1]
    assert float(robust.cvar(j30, 0.95)) == pytest.approx((top[0] + 0.5 * top[1]) / 1.5)


def test_measure_parsing():
    assert str(robust.parse_measure("cvar:0.9")) == "cvar:0.9"
    assert robust.parse_measure("mean").kind == "mean"
    for bad in ("cvar:1", "cvar:x", "var:0.9", "cvar"):
        with pytest.raises(ConfigError, match="mean or cvar:a"):
            robust.parse_measure(bad)


@pytest.fixture(scope="module")
def case():
    cfg = Config.load(None, list(SHORT))
    base, _ = prepare(cfg)
    setup, _ = loop.prepare(base, [0.5])
    return cfg, base, setup


def _design(base):
    return np.array(
        [float(base.gaskets.stiffness), float(base.gaskets.count), float(base.gaskets.spacing)]
    )


@pytest.mark.slow
def test_zero_width_conditions_give_the_nominal_j(case):
    cfg, base, setup = case
    speed = float(base.uuv.speed)
    # One key, as in the optimiser test below: the same compiled block serves both.
    u = un.parse({"uuv.speed": f"normal:{speed!r}:0"})
    c = robust.conditions(cfg, u, base, 8, 0)
    d = _design(base)
    values, status, _ = robust.hard_block(
        np.stack([d, d]),
        setup.hard,
        robust.scalar_objective(setup.obj_hard),
        c,
        robust.Measure("cvar", 0.9),
    )
    nominal = ob.evaluate(dz.Design(*d), setup.hard, robust.scalar_objective(setup.obj_hard))
    assert np.all(status == 0)
    assert values[0] == pytest.approx(float(nominal.objective), rel=1e-12, abs=1e-12)


@pytest.mark.slow
def test_sampled_j_equals_configs_built_one_by_one_and_cvar_is_their_worst_tenth(case):
    """The batch outside the optimiser: each condition as its own config, trimmed there."""
    cfg, base, setup = case
    u = un.parse({"uuv.speed": "uniform:0.5:2.0"})
    c = robust.conditions(cfg, u, base, 8, 0)
    d = _design(base)
    obj = robust.scalar_objective(setup.obj_hard)
    _, _, t = robust.hard_block(np.stack([d, d]), setup.hard, obj, c, robust.Measure("mean"))
    own = []
    for v in np.asarray(c.sections["uuv"].speed):
        p, _ = prepare(cfg.with_values(uuv={"speed": float(v)}, sim={"contact": "hard"}))
        p = dz.padded(p)  # the optimiser's slots: the programs of setup.hard
        own.append(float(ob.evaluate(dz.of_params(p), p, obj).objective))
    np.testing.assert_allclose(np.asarray(t.objective)[0], own, rtol=1e-9)
    top = np.sort(own)[::-1]  # (1 − 0.9)·8 = 0.8 of the worst value
    assert float(robust.cvar(jnp.asarray(own), 0.9)) == pytest.approx(top[0], rel=1e-12)
    assert float(robust.cvar(jnp.asarray(own), 0.75)) == pytest.approx(top[:2].mean(), rel=1e-12)


@pytest.mark.slow
def test_robust_design_beats_the_nominal_optimum_in_the_tail(tmp_path, w05):
    """Speed uniform in 0.5–2 m/s: the robust (CVaR 0.9) design's p90 J on a fresh
    sample is no worse than the nominal optimum's (the w05 run's, ``--nominal``)."""
    from optimize.cli import main

    cfg = tmp_path / "case.toml"
    cfg.write_text('[uncertainty]\nseed = 0\nsamples = 8\n"uuv.speed" = "uniform:0.5:2.0"\n')
    out = tmp_path / "r"
    args = [
        str(cfg),
        *sum((["--set", s] for s in SHORT), []),
        "--weight",
        "0.5",
        "--robust",
        "cvar:0.9",
        "--nominal",
        str(w05),
        "--robust-steps",
        "3",
        "--fresh-samples",
        "32",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    r = json.loads((out / "result.json").read_text())
    nominal = json.loads((w05 / "result.json").read_text())
    assert r["nominal_optimum"]["design"] == nominal["design"]
    ev = r["evaluation"]
    assert ev["samples"] == 32 and ev["contact"] == "hard"
    robust_p90 = ev["robust_design"]["objective"]["p90"]
    nominal_p90 = ev["nominal_optimum"]["objective"]["p90"]
    print(
        f"p90 J on the fresh sample: robust {robust_p90:.5f}, nominal optimum "
        f"{nominal_p90:.5f}, margin {ev['p90_J_margin']:.5f}"
    )
    # Able to fail: the robust step must move off the nominal design and beat it in the
    # tail by a margin (measured: p90 0.925 against 94.2, the nominal n = 2 design strikes
    # the wall at the slow end of the speed range), not tie it by keeping it.
    assert r["design"] != r["nominal_optimum"]["design"]
    assert robust_p90 < 0.5 * nominal_p90 and ev["p90_J_margin"] > 0
    assert r["objective"] <= r["nominal_optimum"]["robust_objective"]  # the nominal is a candidate
    for who in ("robust_design", "nominal_optimum"):
        for m in ("pitch_sub_deg", "peak_load_N"):
            s = ev[who][m]
            assert s["mean"] <= s["p90"] <= s["max"]
    assert np.isfinite(r["nominal_J"]) and (out / "best.toml").is_file()
    assert "[uncertainty]" in (out / "best.toml").read_text()


@pytest.mark.slow
def test_robust_flags_are_checked(tmp_path, capsys):
    from optimize.cli import main

    assert main(["--weight", "0.5", "--robust", "cvar:0.9", "--out", str(tmp_path / "a")]) == 2
    assert "no [uncertainty] table" in capsys.readouterr().err
    assert main(["--weight", "0.5", "--samples", "8"]) == 2
    assert "only with --robust" in capsys.readouterr().err
    assert main(["--pareto", "3", "--robust", "mean"]) == 2
    assert "cannot be combined with --pareto" in capsys.readouterr().err
    cfg = tmp_path / "case.toml"
    cfg.write_text('[uncertainty]\n"uuv.speed" = "uniform:0.5:2.0"\n')
    assert main([str(cfg), "--weight", "0.5", "--robust", "mean", "--nominal", str(tmp_path)]) == 2
    assert "no result.json there" in capsys.readouterr().err
