"""The optimiser (``optimize/``): loop, rounding, outputs, interruptions, Pareto."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import SHORT

from optimize import cli, loop
from optimize import design as dz
from optimize import objective as ob
from sepjax import metrics as mx
from sepjax.case import prepare
from sepjax.commands import cli as sepjax_cli
from sepjax.config import Config

SETS = [a for s in SHORT for a in ("--set", s)]


def run(*argv):
    return cli.main([*argv, *SETS])


# The tests that share the w05 run (conftest; test_robust starts from it too) and
# the optimiser's compiled step on the short case go to one xdist worker.
W05 = pytest.mark.xdist_group("w05")


@W05
@pytest.mark.slow
def test_final_integer_design_is_within_one_percent_of_the_best_grid_point(w05, short_params):
    result = json.loads((w05 / "result.json").read_text())
    setup, _ = loop.prepare(short_params, [0.5])
    b = setup.bounds
    k = np.geomspace(b.stiffness_min, b.stiffness_max, 5)
    n = np.round(np.linspace(b.count_min, b.count_max, 5))
    f = np.linspace(0, 1, 5)
    kk, nn, ff = (a.ravel() for a in np.meshgrid(k, n, f, indexing="ij"))
    ss = b.spacing_min + ff * (b.spacing_max(nn) - b.spacing_min)
    # In blocks of the (1, 5) shape and run length the screen compiled for the w05
    # run (stage 2, all J reads, ends before the search does), so the grid reuses
    # that program: 25 blocks of 5 hard-mode designs.
    blocks = [
        loop.hard_terms(
            *(jnp.asarray(a[None, i : i + 5]) for a in (kk, nn, ss)), setup.search, setup.obj_hard
        )
        for i in range(0, len(kk), 5)
    ]
    j = np.concatenate([np.asarray(t.objective)[0] for t in blocks])
    valid = np.concatenate([mx.status(t.metrics)[0] for t in blocks]) == mx.OK
    assert j.shape == (125,) and valid.sum() > 30  # 42 of the 125 separate cleanly
    assert result["objective"] <= 1.01 * np.min(j[valid])  # the best valid grid point
    assert result["metrics"]["valid"]
    assert isinstance(result["design"]["count"], int)
    assert result["contact"] == "hard" and result["objective"] < 1.0  # better than the config's own


@W05
@pytest.mark.slow
def test_outputs_are_complete_and_best_toml_reproduces_the_result(w05, tmp_path):
    rows = list(csv.DictReader(open(w05 / "history.csv")))
    assert list(rows[0]) == list(loop.HISTORY_COLUMNS)
    assert [int(r["step"]) for r in rows] == list(range(12))
    # Step 0 is the screen's best design (held a little inside the box), not the
    # config's, and every step keeps its integer count.
    with np.load(w05 / "checkpoint.npz") as f:
        screened = f["start"][0]
    assert float(rows[0]["stiffness"]) == pytest.approx(screened[0], rel=1e-9)
    assert {float(r["count"]) for r in rows} == {screened[1]} and screened[1] == round(screened[1])
    assert np.isfinite(float(rows[0]["objective"]))
    for name in ("objective.png", "design.png", "best.toml", "result.json"):
        assert (w05 / name).stat().st_size > 0
    result = json.loads((w05 / "result.json").read_text())
    assert set(result["design"]) == {"stiffness", "count", "spacing"}
    best = tomllib.loads((w05 / "best.toml").read_text())
    assert best["gaskets"]["count"] == result["design"]["count"]
    assert best["sim"]["contact"] == "hard"
    out = tmp_path / "rerun"
    assert (
        sepjax_cli.main(["simulate", str(w05 / "best.toml"), "--out", str(out), "--no-plots"]) == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    for key in ("pitch_sub_deg", "peak_load_N", "load_fluctuation_N", "exit_time_s"):
        assert summary[key] == pytest.approx(result["metrics"][key], rel=1e-9), key


@W05
@pytest.mark.slow
def test_a_second_step_does_not_recompile(short_params):
    setup, _ = loop.prepare(short_params, [0.5])
    state = loop.initial_state(setup)
    state = loop.advance(state, setup, 0.1, 10)
    size = loop.compiled_steps()
    state = loop.advance(state, setup, 0.1, 10)
    assert loop.compiled_steps() == size
    assert state.step == 2 and len(state.history) == 2


@W05
@pytest.mark.slow
def test_a_non_finite_step_leaves_the_design_and_the_adam_state_unchanged(short_params):
    import jax

    setup, _ = loop.prepare(short_params, [0.5])
    state = loop.advance(loop.initial_state(setup), setup, 0.1, 10)  # moments now non-zero
    o = setup.obj_smooth
    bad = ob.Objective(o.weight, o.pitch_ref * np.nan, o.load_ref, o.tau_pitch, o.tau_load)
    z, opt, t = loop.step(
        jnp.asarray(state.z),
        jnp.asarray(state.count),
        state.opt_state,
        0.1,
        setup.smooth,
        bad,
        setup.bounds,
    )
    assert not np.isfinite(np.asarray(t.objective)).any()
    np.testing.assert_array_equal(np.asarray(z), state.z)
    leaves = zip(jax.tree_util.tree_leaves(opt), jax.tree_util.tree_leaves(state.opt_state))
    assert all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in leaves)  # count too


# --evaluate compiles the objective tests' value_and_grad program: share their worker.
@pytest.mark.xdist_group("objective-gradient")
@pytest.mark.slow
def test_evaluate_prints_j_and_the_physical_gradient(capsys, short_params):
    assert run("--weight", "0.5", "--evaluate", "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["objective"] == pytest.approx(1.0, abs=1e-12)
    assert set(out["gradient"]) == {"stiffness", "count", "spacing"}
    assert (
        run("--weight", "0.5", "--evaluate", "--json", "--design", "stiffness=8e5,count=16.5") == 0
    )
    other = json.loads(capsys.readouterr().out)
    assert other["design"]["count"] == 16.5 and other["objective"] != out["objective"]
    # the library's gradient: smooth, relaxed count (float64 scalars, as the CLI's
    # design is, so this and test_objective reuse the CLI's program)
    p = ob.with_mode(short_params, "smooth")
    obj = ob.baseline(short_params, 0.5)
    d = dz.Design(*np.array([8e5, 16.5, float(p.gaskets.spacing)]))
    _, g = ob.value_and_grad_jit(d, p, obj)
    assert other["gradient"]["stiffness"] == pytest.approx(float(g.stiffness), rel=1e-10)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--weight", "1.5", "--out", "x"], "--weight = 1.5: must be in [0, 1]"),
        (["--weight", "0.5", "--steps", "0"], "--steps = 0: must be an integer >= 1"),
        (["--out", "x"], "--weight: required"),
        (
            ["--weight", "0.5", "--evaluate", "--design", "count=50"],
            "--design: count = 50.0: must be in [2, 40]",
        ),
        (
            ["--weight", "0.5", "--evaluate", "--design", "stiffness=1e9"],
            "--design: stiffness = 1000000000.0: must be in [50000, 5e+06] N/m",
        ),
        (["--weight", "0.5", "--screen", "-1"], "--screen = -1: must be an integer >= 0"),
        (["--weight", "0.5", "--evaluate", "--design", "colour=1"], "unknown"),
        (["--resume", "/nonexistent"], "--resume /nonexistent: no run.json"),
    ],
)
def test_bad_arguments_get_one_line_and_exit_2(capsys, argv, message):
    assert run(*argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err


@W05
@pytest.mark.slow
def test_ctrl_c_keeps_the_best_design_and_resume_continues(tmp_path, monkeypatch):
    out = tmp_path / "run"
    real = loop.advance

    def interrupt_at_4(state, *a):
        if state.step == 4:
            raise KeyboardInterrupt
        return real(state, *a)

    monkeypatch.setattr(loop, "advance", interrupt_at_4)
    assert (
        run("--weight", "0.5", "--steps", "8", "--screen", "0", "--out", str(out), "--no-plots")
        == 130
    )
    result = json.loads((out / "result.json").read_text())
    assert result["interrupted"] and result["steps"] == 4
    assert (out / "best.toml").is_file()
    monkeypatch.setattr(loop, "advance", real)
    assert cli.main(["--resume", str(out), "--no-plots"]) == 0
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert [int(r["step"]) for r in rows] == list(range(8))
    resumed = json.loads((out / "result.json").read_text())
    assert resumed["objective"] <= result["objective"]  # never a worse design on disk
    # A result.json better than anything the run finds is kept, best.toml its design.
    result["objective"] = -1.0
    (out / "result.json").write_text(json.dumps(result))
    assert cli.main(["--resume", str(out), "--steps", "9", "--no-plots"]) == 0
    assert json.loads((out / "result.json").read_text())["objective"] == -1.0
    best = tomllib.loads((out / "best.toml").read_text())["gaskets"]
    assert best["count"] == result["design"]["count"]
    assert best["stiffness"] == result["design"]["stiffness"]


@W05  # after the w05 run, so the subprocess finds its programs in the persistent cache
@pytest.mark.slow
def test_sigkill_loses_at_most_the_steps_since_the_last_checkpoint(tmp_path):
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "optimize",
        "--weight",
        "0.5",
        "--steps",
        "400",
        "--checkpoint-every",
        "2",
        "--screen",
        "0",
        "--out",
        str(out),
        "--no-plots",
        *SETS,
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            if (out / "checkpoint.npz").exists():
                with np.load(out / "checkpoint.npz") as f:
                    if int(f["step"]) >= 4:
                        break
            time.sleep(0.2)
        else:
            pytest.fail("no checkpoint within 240 s")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    with np.load(out / "checkpoint.npz") as f:
        saved = int(f["step"])
    assert saved >= 4 and saved % 2 == 0
    # Every checkpointed step is in the history (a kill after the history was
    # written and before the checkpoint leaves one row pair more).
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert [int(r["step"]) for r in rows][:saved] == list(range(saved))
    assert len(rows) in (saved, saved + 2)
    assert cli.main(["--resume", str(out), "--steps", str(saved + 2), "--no-plots"]) == 0
    rows = list(csv.DictReader(open(out / "history.csv")))
    assert [int(r["step"]) for r in rows] == list(range(saved + 2))


@pytest.mark.xdist_group("distributed")  # with the run's two-process twin
@pytest.mark.slow
def test_pareto_front_stiffness_rises_from_the_load_end_to_the_pitch_end(pareto):
    out = pareto
    rows = list(csv.DictReader(open(out / "pareto.csv")))
    assert [float(r["weight"]) for r in rows] == [0.0, 1.0]
    k_load, k_pitch = (float(r["stiffness"]) for r in rows)
    assert k_load < k_pitch
    assert (out / "pareto.png").stat().st_size > 0


@W05
@pytest.mark.slow
def test_resumed_config_matches_the_original(w05, short_params):
    base, _ = prepare(Config.load(w05 / "config.toml"))
    assert float(base.uuv.thrust) == float(short_params.uuv.thrust)
    assert base.sim.n_steps == short_params.sim.n_steps


def test_rounding_never_keeps_a_design_that_strikes_the_tube():
    from sepjax import metrics as mx

    j = np.array([[0.7, 0.9, 1.0], [0.5, np.nan, 0.8]])
    ok, hit, nan = mx.OK, mx.STRIKE, mx.NONFINITE
    # The best J strikes the wall in both rows: the best valid design wins.
    assert list(loop.choose(j, np.array([[hit, ok, ok], [hit, nan, ok]]))) == [1, 2]
    # No valid candidate at all: the least finite J is kept (its status says why).
    assert list(loop.choose(j, np.array([[hit, hit, mx.NO_EXIT], [hit, nan, hit]]))) == [0, 0]


def test_objective_png_marks_the_hard_mode_j_of_each_integer_design(tmp_path):
    from optimize import plots as pl

    # (weight index, step, J, P/P0, F/F0, k_e, n, Δl): a smooth history at n = 2
    history = [(0, s, 0.6 - 0.01 * s, 0.5, 0.7, 1e6 * (1 + 0.1 * s), 2.0, 2.7) for s in range(5)]
    marks = [
        (0, 0.48, "start"),
        (4, 0.44, "Adam's best"),
        (4, 0.45, "Adam's last"),
        (4, 0.435, "final (after the polish, full run)"),
    ]
    fig_j, fig_d = pl.history_plots(tmp_path, history, hard=marks)
    ax = fig_j.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(ax.get_lines()) == 3 + len(marks)  # J, P/P0, F/F0, then one per mark
    for (step, j, label), line in zip(marks, ax.get_lines()[3:]):
        assert f"{label}, hard mode: J = {j:.4g}" in labels
        assert (line.get_xdata()[0], line.get_ydata()[0]) == (step, j)
    np.testing.assert_array_equal(fig_d.axes[1].get_lines()[0].get_ydata(), 2.0)  # n held
    assert (tmp_path / "objective.png").stat().st_size > 0


def test_a_design_that_breaks_a_design_limit_is_never_chosen():
    j = np.array([[0.4, 0.6, 0.9]])
    ok = np.full((1, 3), mx.OK)
    # The best J breaks its limit (g > 0): the best design that meets every limit wins.
    assert list(loop.choose(j, ok, np.array([[0.3, -0.1, -0.5]]))) == [1]
    assert list(loop.choose(j, ok, np.array([[0.3, 1e-12, -0.5]]))) == [1]  # on the limit
    # Without limits (violation −inf) the choice is the plain one.
    assert list(loop.choose(j, ok, np.full((1, 3), -np.inf))) == [0]


def test_the_design_table_narrows_the_uniform_search_box(short_params):
    from optimize.constraints import DesignTable

    base = dz.padded(short_params)
    wide = loop.bounds_for(base, DesignTable({}))
    assert wide == dz.Bounds.for_params(base)
    b = loop.bounds_for(
        base, DesignTable.read({"count": 12, "stiffness": [1e5, 2e6], "min_gap_m": 0.08})
    )
    assert (b.count_min, b.count_max) == (12.0, 12.0)
    assert (b.stiffness_min, b.stiffness_max, b.spacing_min) == (1e5, 2e6, 0.08)
    assert loop.screen_designs(b, 8)[:, 1].tolist() == [12.0] * 9  # one count on the face
    r = loop.bounds_for(base, DesignTable.read({"count": [4, 9]}))
    assert (r.count_min, r.count_max) == (4.0, 9.0)
    with pytest.raises(ValueError, match=r"design.count = \[4, 99\]: must be within \[2, "):
        loop.bounds_for(base, DesignTable.read({"count": [4, 99]}))


def _design_toml(tmp_path, **limits):
    path = tmp_path / "design.toml"
    path.write_text("[design]\n" + "".join(f"{k} = {v}\n" for k, v in limits.items()))
    return path


@W05  # beside the w05 run: the unconstrained optimum it is measured against
@pytest.mark.slow
def test_the_uniform_optimiser_honours_a_clearance_limit(w05, tmp_path, capsys):
    free = json.loads((w05 / "result.json").read_text())
    assert free["metrics"]["min_clearance_mm"] < 10  # the free optimum keeps too little
    out = tmp_path / "run"
    cfg = _design_toml(tmp_path, min_clearance_mm=10)
    assert run(str(cfg), "--weight", "0.5", "--steps", "12", "--out", str(out), "--no-plots") == 0
    r = json.loads((out / "result.json").read_text())
    [row] = r["constraints"]
    assert row["key"] == "min_clearance_mm" and row["limit"] == 10 and row["satisfied"]
    assert r["feasible"] and r["metrics"]["min_clearance_mm"] >= 10 == row["limit"]
    assert row["value"] == r["metrics"]["min_clearance_mm"]
    assert r["objective"] > free["objective"]  # the limit costs J
    printed = capsys.readouterr().out
    assert "design.min_clearance_mm = 10: " in printed and "minimum wall clearance [mm]" in printed
    assert r["table"]["design"]["min_clearance_mm"] == row["value"]
    assert r["table"]["baseline"]["objective"] == pytest.approx(1.0, rel=1e-9)
    # best.toml is the constrained design, and reruns to its clearance
    sim = tmp_path / "sim"
    assert (
        sepjax_cli.main(["simulate", str(out / "best.toml"), "--out", str(sim), "--no-plots"]) == 0
    )
    summary = json.loads((sim / "summary.json").read_text())
    assert summary["min_clearance_mm"] == pytest.approx(row["value"], rel=1e-9)
    # an impossible limit (more than the 20 mm radial gap): exit 4, one line, nothing feasible
    out = tmp_path / "none"
    cfg = _design_toml(tmp_path, min_clearance_mm=25)
    argv = (str(cfg), "--weight", "0.5", "--steps", "1", "--screen", "4", "--out", str(out))
    assert run(*argv, "--no-plots") == 4
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert err == [err[0]] and "no design met every [design] limit" in err[0]
    r = json.loads((out / "result.json").read_text())
    assert not r["feasible"] and not r["constraints"][0]["satisfied"]
