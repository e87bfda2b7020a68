"""The graded optimiser: its parametrisation, its gradient, its constraints, its files."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT, make_params

from optimize import constraints, graded


def _space(p, vary=constraints.GRADED_VARY, min_gap=0.05):
    n = int(p.gaskets.count)
    x0 = tuple(float(v) for v in np.asarray(p.gaskets.first + np.arange(n) * p.gaskets.spacing))
    return graded.Space(n, float(p.tube.length), graded.STIFFNESS, min_gap, vary, x0)


def test_every_design_vector_is_a_valid_layout_and_the_start_maps_back():
    p = make_params()
    space = _space(p)
    rng = np.random.default_rng(0)
    for scale in (0.1, 3.0, 30.0):
        lay = space.layout(jnp.asarray(rng.normal(0, scale, space.size)))
        k = np.concatenate([lay.stiffness_left, lay.stiffness_right])
        lo, hi = graded.STIFFNESS  # to rounding: exp(log 5e4) may be 49999.999…
        assert np.all((k >= lo * (1 - 1e-12)) & (k <= hi * (1 + 1e-12)))
        x = np.asarray(lay.positions)
        assert x[0] >= 0 and x[-1] <= float(p.tube.length) + 1e-12
        assert np.all(np.diff(x) >= 0.05 - 1e-12)
    k_l, k_r = np.geomspace(1e5, 2e6, 20), np.full(20, 7e5)
    back = space.layout(jnp.asarray(space.start(k_l, k_r, space.fixed_positions)))
    np.testing.assert_allclose(back.stiffness_left, k_l, rtol=1e-10)
    np.testing.assert_allclose(back.stiffness_right, k_r, rtol=1e-10)
    np.testing.assert_allclose(back.positions, space.fixed_positions, rtol=1e-10, atol=1e-12)
    # a layout packed tighter than min_gap_m cannot be a start
    with pytest.raises(ValueError, match="design.min_gap_m"):
        _space(p, min_gap=0.2).start(k_l, k_r, space.fixed_positions)


@pytest.mark.parametrize(
    "table, message",
    [
        ({"min_clearence_mm": 10}, "design.min_clearence_mm = 'min_clearence_mm': must be one of"),
        ({"max_vibration_N": "low"}, "design.max_vibration_N = 'low': must be a finite number"),
        ({"stiffness": [5e6, 5e4]}, "design.stiffness = [5000000.0, 50000.0]: must be [lo, hi]"),
        ({"count": 2.5}, "design.count = 2.5: must be an integer >= 2"),
        (
            {"count": [20, 10]},
            "design.count = [20, 10]: must be an integer >= 2 (fixed) or [lo, hi]",
        ),
        ({"vary": ["count"]}, "design.vary = ['count']: must be a non-empty list"),
    ],
)
def test_a_bad_design_table_is_one_line(table, message):
    with pytest.raises(ValueError) as e:
        constraints.DesignTable.read(table)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


@pytest.mark.slow
def test_the_reverse_mode_gradient_matches_central_differences(short_params):
    """∂J/∂z (reverse mode, checkpointed) along per-gasket stiffnesses of both walls and
    position logits, against central differences, 1e-3 relative."""
    p = short_params
    space = _space(p)
    goal = graded.goal_for(p, 0.5, 0.5, 0.01, "smooth")
    lim = {"min_clearance_mm": 15.0}

    def f(z):  # differentiated inside the program, as the optimiser's step is
        m = graded.rollout(graded.apply(p, space.layout(z)), temperature=goal.temperature).metrics
        return graded.lagrangian(
            goal.value(m),
            constraints.violations(m, tuple(lim), tuple(lim.values())),
            jnp.asarray([0.5]),
        )

    z0 = jnp.asarray(space.start(np.full(20, 5e5), np.full(20, 5e5), space.fixed_positions))
    z0 = z0 + 0.3 * jnp.sin(jnp.arange(space.size))  # off the uniform point
    g = np.asarray(jax.jit(jax.grad(f))(z0))
    run = jax.jit(f)
    h = 1e-4
    for i in (3, 17, 20 + 12, 40 + 5, 40 + 14):
        e = jnp.zeros(space.size).at[i].set(h)
        fd = (float(run(z0 + e)) - float(run(z0 - e))) / (2 * h)
        assert abs(fd) > 1e-5, i
        assert g[i] == pytest.approx(fd, rel=1e-3), (i, g[i], fd)


GRADES = (5e4, 1e5, 2e5, 5e5, 1e6, 2e6, 5e6)  # a catalogue [N/m]
# The graded fixture's [design]; the Ctrl-C and infeasible-table tests run it too, so
# they load the fixture's compiled programs (the catalogue changes the step program).
DESIGN = (
    f'[design]\nvary = ["stiffness"]\nmin_clearance_mm = 14.0\nstiffness_grades = {list(GRADES)}\n'
)


def _graded_main(cfg, out, *more) -> int:
    """``python -m optimize CFG --weight 0.5 --layout graded`` on the short case."""
    from optimize import cli

    sets = [a for s in SHORT for a in ("--set", s)]
    argv = [str(cfg), "--weight", "0.5", "--layout", "graded", "--out", str(out), "--no-plots"]
    return cli.main([*argv, *sets, *more])


@pytest.fixture(scope="module")
def graded_run(tmp_path_factory):

    out = tmp_path_factory.mktemp("graded") / "run"
    cfg = out.parent / "design.toml"
    cfg.write_text(DESIGN)
    code = _graded_main(cfg, out, "--steps", "3")
    return code, out


@pytest.mark.slow
@pytest.mark.xdist_group("graded")
def test_a_graded_run_returns_a_hard_feasible_design_that_simulate_reproduces(graded_run, tmp_path):
    from sepjax.commands import cli

    code, out = graded_run
    assert code == 0
    r = json.loads((out / "result.json").read_text())
    g = r["graded"]
    assert g["feasible"] and all(c["satisfied"] for c in g["constraints"])
    assert g["table"]["min_clearance_mm"] >= 14.0
    assert g["table"]["objective"] <= r["best_uniform"]["table"]["objective"]
    assert len(g["layout"]["stiffness_left"]) == 20
    # rounded to the catalogue: every k a grade, still feasible, its J against the graded one
    c = r["rounded"]
    assert c["feasible"] and all(row["satisfied"] for row in c["constraints"])
    assert set(c["layout"]["stiffness_left"] + c["layout"]["stiffness_right"]) <= set(GRADES)
    assert c["layout"]["positions"] == g["layout"]["positions"]  # vary = ["stiffness"]
    assert r["rounded_over_graded"] == c["table"]["objective"] / g["table"]["objective"]
    assert r["rounding_evaluations"] > 40  # at least one pass over the 40 stiffnesses
    # best.toml is the catalogue layout; hard-mode simulate gives the metrics reported
    sim = tmp_path / "sim"
    assert (
        cli.main(
            [
                "simulate",
                str(out / "best.toml"),
                "--set",
                'sim.contact="hard"',
                "--out",
                str(sim),
                "--no-plots",
            ]
        )
        == 0
    )
    s = json.loads((sim / "summary.json").read_text())
    for k in ("pitch_sub_deg", "peak_load_N", "min_clearance_mm", "vibration_load_N"):
        assert s[k] == pytest.approx(c["table"][k], rel=1e-12), k


@pytest.mark.slow
@pytest.mark.xdist_group("graded")  # the fixture's programs: only the limit's value differs
def test_an_infeasible_design_table_exits_non_zero_with_one_line(tmp_path, capsys):
    cfg = tmp_path / "design.toml"  # more than the 20 mm radial gap: no layout can keep it
    cfg.write_text(DESIGN.replace("= 14.0", "= 25.0"))
    code = _graded_main(cfg, tmp_path / "run", "--steps", "1")
    assert code == 4
    errors = [x for x in capsys.readouterr().err.splitlines() if x.startswith("optimize: error")]
    assert len(errors) == 1 and "no layout met every [design] constraint" in errors[0]
    assert json.loads((tmp_path / "run" / "result.json").read_text())["graded"] is None


def test_snapping_keeps_the_least_gap_and_the_tube():
    p = make_params()
    space = _space(p, min_gap=0.1)
    x = np.array(space.fixed_positions)
    x[3] = x[2] + 0.101  # two gaskets just over the least gap apart
    lay = graded.Layout(np.full(20, 3.1e5), np.full(20, 7.7e5), x)
    left, right, cells = graded.snap(lay, (1e5, 3e5, 1e6), 0.025, space)
    assert left.tolist() == [1] * 20 and right.tolist() == [2] * 20  # nearest in log k
    xs = cells * 0.025
    assert np.all(np.diff(xs) >= 0.1 - 1e-12) and xs[-1] <= float(p.tube.length)
    assert np.abs(xs - x).max() < 0.05
    with pytest.raises(
        ValueError, match="design.position_step_mm = 1000.0: must be fine enough to fit 20 gaskets"
    ):
        graded.snap(lay, (1e5,), 1.0, space)


@pytest.mark.slow
@pytest.mark.xdist_group("graded")  # the fixture's programs (the same [design])
def test_ctrl_c_keeps_a_checkpoint_and_resume_ends_where_an_unbroken_run_ends(
    graded_run, tmp_path, monkeypatch, capsys
):
    """The fixture's run is the unbroken one; the resumed run reads its config back from
    the run's folder and finds the fixture's compiled programs in the cache."""
    from optimize import cli

    code, whole = graded_run
    assert code == 0
    cfg = tmp_path / "design.toml"
    cfg.write_text(DESIGN)

    def main(out, *more):
        return _graded_main(cfg, out, "--steps", "3", *more)

    make_step = graded.make_step

    def interrupted_step(*args):
        step, adam = make_step(*args)
        calls = [0]

        def step_then_stop(*a):
            calls[0] += 1
            if calls[0] == 3:  # Ctrl-C during the third Adam step
                raise KeyboardInterrupt
            return step(*a)

        return step_then_stop, adam

    monkeypatch.setattr(graded, "make_step", interrupted_step)
    broken = tmp_path / "broken"
    assert main(broken, "--checkpoint-every", "1") == 130  # checkpoints at steps 1, 2, Ctrl-C
    assert "--resume" in capsys.readouterr().err
    part = json.loads((broken / "result.json").read_text())
    assert part["interrupted"] and part["steps"] == 1  # steps 0 and 1 scored, 2 not taken
    monkeypatch.setattr(graded, "make_step", make_step)
    assert cli.main(["--resume", str(broken), "--no-plots"]) == 0
    a = json.loads((whole / "result.json").read_text())
    b = json.loads((broken / "result.json").read_text())
    assert [h["step"] for h in b["history"]] == [0, 1, 2, 3] and not b["interrupted"]
    for ha, hb in zip(a["history"], b["history"]):
        assert hb["hard_objective"] == pytest.approx(ha["hard_objective"], rel=1e-12)
    np.testing.assert_allclose(
        b["graded"]["layout"]["stiffness_left"], a["graded"]["layout"]["stiffness_left"], rtol=1e-12
    )
    assert b["graded"]["table"]["objective"] == pytest.approx(
        a["graded"]["table"]["objective"], rel=1e-12
    )


def test_a_metric_the_run_did_not_produce_breaks_its_limit_without_a_nan():
    import jax

    from sepjax import metrics as mx

    def g_of(speed):
        fields = {f: jnp.asarray(1.0) for f in mx.Metrics._fields}
        m = mx.Metrics(**(fields | {"exit_speed": speed}))
        return constraints.violations(m, ("min_exit_speed_mps",), jnp.asarray([6.0]))[0]

    assert float(g_of(jnp.asarray(3.0))) == pytest.approx(0.5)  # (6 − 3)/6
    assert float(g_of(jnp.asarray(jnp.nan))) == 1.0  # no exit: broken by one unit
    assert float(jax.grad(g_of)(jnp.asarray(jnp.nan))) == 0.0  # and no NaN in its gradient
    assert float(jax.grad(g_of)(jnp.asarray(3.0))) == pytest.approx(-1 / 6)


@pytest.mark.slow
def test_a_robust_graded_layout_is_scored_over_conditions_built_one_by_one(tmp_path):
    """``--layout graded --robust cvar:0.75``: the reported J is the CVaR of the hard J
    over the M search conditions and each limit's value their worst, checked against
    each condition built as its own config (trim redone there)."""
    from optimize import design as dz
    from sepjax import uncertainty as un
    from sepjax.case import prepare
    from sepjax.config import Config
    from sepjax.integrate import simulate

    unc = '"uuv.speed" = "uniform:0.8:1.6"\n"gaskets.stiffness" = "relative_normal:0:0.1"\n'
    cfg = tmp_path / "case.toml"
    cfg.write_text(
        '[gaskets]\ncount = 3\n[design]\nvary = ["stiffness"]\nmin_clearance_mm = 10.0\n'
        f"[uncertainty]\nseed = 0\nsamples = 4\n{unc}"
    )
    out = tmp_path / "run"
    more = (
        "--steps",
        "2",
        "--checkpoint-every",
        "1",
        "--robust",
        "cvar:0.75",
        "--fresh-samples",
        "4",
    )
    assert _graded_main(cfg, out, *more) == 0
    r = json.loads((out / "result.json").read_text())
    g, rr = r["graded"], r["robust"]
    assert g["feasible"] and rr["measure"] == "cvar:0.75" and rr["samples"] == 4
    assert sum(rr["evaluation"]["graded"]["statuses"].values()) == 4
    assert "uncertainty" in (out / "best.toml").read_text()
    goal = graded.load_checkpoint(out).goals[0]  # hard contact, the nominal baseline's refs
    base = Config.load(cfg, SHORT)  # the user's config: trim redone for each speed
    draws = un.draw(un.of_config(base), dz.SLOTS, 4, 0)  # the optimiser's draw; 3 slots used
    kl, kr = (np.asarray(g["layout"][k]) for k in ("stiffness_left", "stiffness_right"))
    # the positions written out too: the Params of the optimiser's hard runs (one program)
    x = list(g["layout"]["positions"])
    j, clearance = [], []
    for v, f in zip(draws["uuv.speed"], draws["gaskets.stiffness"][:, :3]):
        layout = {"stiffness": list(kl * (1 + f)), "stiffness_right": list(kr * (1 + f))}
        p, _ = prepare(
            base.with_values(
                uuv={"speed": float(v)},
                gaskets=layout | {"positions": x},
                sim={"contact": "hard"},
            )
        )
        m = simulate(p, temperature=goal.temperature).metrics  # not the run's vmapped program
        j.append(float(goal.value(m)))
        clearance.append(1e3 * float(m.min_clearance))
    assert g["table"]["objective"] == pytest.approx(np.mean(np.sort(j)[-1:]), rel=1e-12)
    row = next(c for c in g["constraints"] if c["key"] == "min_clearance_mm")
    assert row["value"] == pytest.approx(min(clearance), rel=1e-12) and row["value"] >= 10.0


@pytest.mark.slow
def test_a_range_of_counts_runs_each_count_and_returns_the_best(tmp_path):
    """``[design] count = [2, 3]``: a graded run per count in count-N/, every J against the
    config's own layout (its baseline scores 1 in each), the best count's files on top."""
    cfg = tmp_path / "case.toml"
    cfg.write_text('[design]\nvary = ["stiffness"]\ncount = [2, 3]\nmin_clearance_mm = 5.0\n')
    out = tmp_path / "run"
    assert _graded_main(cfg, out, "--steps", "2") == 0
    r = json.loads((out / "result.json").read_text())
    rows = {row["count"]: row for row in r["count_search"]}
    assert sorted(rows) == [2, 3]
    subs = {n: json.loads((out / f"count-{n}" / "result.json").read_text()) for n in rows}
    for n, sub in subs.items():
        assert sub["count"] == n and len(sub["graded"]["layout"]["positions"]) == n
        assert sub["baseline"]["table"]["objective"] == pytest.approx(1.0, rel=1e-12)
        assert rows[n]["graded"] == sub["graded"]["table"]["objective"]
    best = min(rows, key=lambda n: rows[n]["graded"])
    assert r["count"] == best and r["graded"] == subs[best]["graded"]
    top, own = ((d / "best.toml").read_text() for d in (out, out / f"count-{best}"))
    assert top == own
    # each count checkpointed at its end: a resume scores the same last step again
    from optimize import cli

    assert cli.main(["--resume", str(out), "--no-plots"]) == 0
    again = json.loads((out / "result.json").read_text())
    assert again["count"] == best
    assert again["graded"]["table"]["objective"] == pytest.approx(
        r["graded"]["table"]["objective"], rel=1e-12
    )
    assert [h["step"] for h in again["history"]] == [h["step"] for h in r["history"]]


def test_the_best_of_counts_prefers_a_verified_layout_then_a_feasible_uniform():
    from types import SimpleNamespace as NS

    def result(graded_j, uniform_j, uniform_ok, verified):
        g = None if graded_j is None else NS(objective=graded_j)
        return NS(
            graded=g,
            rounded=None,
            best_params=object() if verified else None,
            uniform=NS(objective=uniform_j, feasible=uniform_ok),
        )

    a, b = result(0.5, 0.6, True, True), result(0.4, 0.3, True, True)
    assert graded.best_of_counts({2: a, 3: b}) is b  # the least verified J
    c, d = result(None, 0.2, False, False), result(None, 0.9, True, False)
    assert graded.best_of_counts({2: c, 3: d}) is d  # no layout: the feasible uniform
    e = result(0.7, 0.95, True, False)  # graded, but its catalogue rounding failed
    assert graded.best_of_counts({2: c, 3: d, 4: e}) is e
