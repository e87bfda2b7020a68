"""The ``sepjax`` command line."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import SHORT as _SHORT

from sepjax.commands import cli, common

# The shortened case of the other tests, so the CLI runs share their compiled programs.
SHORT = [a for s in _SHORT for a in ("--set", s)]


@pytest.mark.slow
def test_simulate_writes_every_output(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["simulate", "--out", str(out), *SHORT]) == 0
    for name in (
        "trajectory.npz",
        "summary.json",
        "config.toml",
        "motion.png",
        "compression.png",
        "forces.png",
    ):
        assert (out / name).is_file(), name
    z = np.load(out / "trajectory.npz")
    assert set(z.files) == {
        "t",
        "q",
        "qdot",
        "stage",
        "compression_left",
        "compression_right",
        "force_left",
        "force_right",
    }
    assert z["q"].shape == (len(z["t"]), 6) and z["compression_left"].shape == (len(z["t"]), 20)
    assert z["force_left"].shape == z["t"].shape
    s = json.loads((out / "summary.json").read_text())
    for key in (
        "pitch_sub_deg",
        "pitch_uuv_deg",
        "peak_load_N",
        "peak_gasket_force_N",
        "load_fluctuation_N",
        "max_compression_left_mm",
        "max_compression_right_mm",
        "exit_time_s",
        "exit_speed_mps",
        "min_clearance_mm",
        "trim",
        "strikes",
        "valid",
        "status",
    ):
        assert key in s, key
    assert len(s["max_compression_left_mm"]) == 20
    assert s["exit_time_s"] is not None and 0.3 < s["exit_time_s"] < 0.7
    assert set(s["trim"]) == {"thrust_N", "elevator_moment_Nm", "alpha_deg"}
    assert s["valid"] is True and s["status"] == "ok" and s["strikes"] == []
    _check_run_figures(out)
    # The written config reruns to the same result.
    again = tmp_path / "again"
    assert cli.main(["simulate", str(out / "config.toml"), "--out", str(again), "--no-plots"]) == 0
    np.testing.assert_allclose(
        np.load(again / "trajectory.npz")["q"], z["q"], rtol=1e-12, atol=1e-12
    )


def _check_run_figures(out):
    """motion.png and compression.png by content, redrawn from the run's own files."""
    from sepjax.case import load
    from sepjax.output import plots

    arrays = dict(np.load(out / "trajectory.npz"))
    params, _ = load(out / "config.toml")
    motion = plots.motion(arrays, params, out / "motion.png")
    t, st = arrays["t"], arrays["stage"]
    in_tube = t[st <= 2]
    for ax in motion.axes[3:]:  # the sub-vehicle row: stages 1-2 only
        assert ax.get_xlim() == pytest.approx((in_tube[0], in_tube[-1]))
    y_s = motion.axes[4]
    assert y_s.get_ylabel() == "y_s in tube [mm]"
    assert max(np.abs(y_s.get_ylim())) < 100  # millimetres, not the metres after the exit
    for ax in motion.axes:
        assert [x.get_text().strip() for x in ax.texts][:2] == ["lock released", "exit"]
    gap = 1e3 * float(params.tube.radius - params.sub.radius)
    walls = [ln.get_ydata()[0] for ln in y_s.get_lines() if ln.get_linestyle() == ":"]
    assert sorted(walls) == pytest.approx([-gap, gap])  # the walls, ± the radial gap
    comp = plots.compression(arrays, params, out / "compression.png")
    panels = [ax for ax in comp.axes if ax.get_title()]
    bar = [ax for ax in comp.axes if ax.get_ylabel() == "gasket (1 = bottom)"]
    assert len(panels) == 2 and len(bar) == 1
    for ax in panels:
        gaskets = [line for line in ax.lines if line.get_linestyle() != ":"]  # not the limits
        colours = {tuple(line.get_color()) for line in gaskets}
        assert len(gaskets) == 20 and len(colours) == 20  # one colour per gasket


def test_trim_json(capsys):
    assert cli.main(["trim", "--json"]) == 0
    t = json.loads(capsys.readouterr().out)
    assert t["thrust_N"] == pytest.approx(40.42, rel=1e-3)
    assert t["elevator_moment_Nm"] == pytest.approx(4470.44, rel=1e-3)


def test_a_bad_rk4_form_in_the_environment_is_one_line(monkeypatch, capsys):
    from sepjax import stepform

    monkeypatch.setenv("SEPJAX_RK4", "unrolld")
    stepform.rk4_form.cache_clear()
    try:
        assert cli.main(["trim"]) == 2
    finally:
        monkeypatch.undo()
        stepform.rk4_form.cache_clear()
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["sepjax: error: $SEPJAX_RK4 = 'unrolld': must be 'auto', 'unrolled' or 'loop'"]


@pytest.mark.slow
def test_bad_config_exits_2_with_one_line(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[gaskets]\nstiffnes = 1e5\n")
    r = subprocess.run(
        [sys.executable, "-m", "sepjax.commands.cli", "trim", str(cfg)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert lines == ["sepjax: error: unknown key gaskets.stiffnes (did you mean 'stiffness'?)"]


def test_out_refuses_a_non_empty_folder(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("x")
    assert cli.main(["simulate", "--out", str(tmp_path), *SHORT]) == 2
    assert "not empty" in capsys.readouterr().err


def test_force_removes_the_stale_files_of_an_earlier_run_and_nothing_else(tmp_path, capsys):
    from sepjax.output.files import write_text

    out = tmp_path / "run"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own file")
    for name in ("motion.png", "compression.png", "sweep.csv"):  # an earlier sepjax run
        write_text(out / name, "stale")
    assert cli.main(["simulate", "--out", str(out), *SHORT, "--no-plots"]) == 2
    assert "--force removes what sepjax wrote there" in capsys.readouterr().err
    assert cli.main(["simulate", "--out", str(out), *SHORT, "--no-plots", "--force"]) == 0
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "config.toml",
        "notes.txt",
        "summary.json",
        "trajectory.npz",
    ]


@pytest.mark.slow
def test_a_rollout_that_blows_up_exits_3_with_one_line(tmp_path):
    """An absurd cross-flow drag coefficient overflows the sub-vehicle's state in stage 2."""
    args = ["--set", "sub.crossflow_cd=1e12", "--set", "sim.duration=0.6"]
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "sepjax.commands.cli", "simulate", "--out", str(out), *args],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 3
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("sepjax:")]
    # released at 0.5 s, it overflows within steps; in hard contact the runaway state
    # has already crossed the exit station (stage 3) at its last finite step
    assert len(lines) == 1 and "not finite at t = 0.5" in lines[0]
    assert re.search(r"\(stage [23]\)", lines[0]), lines[0]
    assert "last finite state" in lines[0]
    assert not out.exists()  # nothing untrustworthy is written


@pytest.mark.slow
def test_a_smooth_run_is_compared_with_hard_and_says_where_they_differ(tmp_path, capsys):
    out, ref = tmp_path / "smooth", tmp_path / "hard"
    assert cli.main(["simulate", "--out", str(ref), *SHORT, "--no-plots"]) == 0
    argv = ["simulate", "--out", str(out), *SHORT, "--set", 'sim.contact="smooth"', "--no-plots"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    h = json.loads((ref / "summary.json").read_text())
    assert s["contact"] == "smooth" and h["contact"] == "hard" and "smooth_vs_hard" not in h
    for k, r in s["smooth_vs_hard"].items():
        assert r == pytest.approx((s[k] - h[k]) / abs(h[k]), rel=1e-9), k
    # the right wall's total variation reads about 24 % low in smooth contact: said once
    assert s["smooth_vs_hard"]["load_fluctuation_N"] < -0.05
    warned = [x for x in err.splitlines() if "smooth contact reads right-wall load" in x]
    assert len(warned) == 1
    assert not any("sub-vehicle peak pitch" in x for x in err.splitlines())  # within 5 %


def test_a_wall_strike_is_a_failed_separation_exit_4_and_flagged_invalid(tmp_path, capsys):
    """Two soft gaskets at the bottom cannot hold the sub-vehicle off the wall."""
    out = tmp_path / "strike"
    # 20 slots, as the other short runs here: their compiled programs serve this one
    args = [
        "--set",
        "gaskets.count=2",
        "--set",
        "gaskets.stiffness=5e4",
        "--set",
        "gaskets.spacing=0.05",
        "--set",
        "gaskets.max_count=20",
        "--no-plots",
    ]
    assert cli.main(["simulate", "--out", str(out), *SHORT, *args]) == common.EXIT_FAILED == 4
    s = json.loads((out / "summary.json").read_text())
    assert s["valid"] is False and s["status"] == "strike"
    wall = [x for x in s["strikes"] if x["kind"] == "wall"]
    assert wall and wall[0]["time_s"] > 0.05 and wall[0]["side"] in ("left", "right")
    assert 0 <= wall[0]["x_m"] <= 3.4866 + 1e-9
    assert s["min_clearance_mm"] < 0  # the metrics are still written
    err = capsys.readouterr().err.splitlines()
    lines = [e for e in err if e.startswith("sepjax: strike: ")]
    assert len(lines) == len({x["kind"] for x in s["strikes"]})  # one line per kind
    wall_line = next(e for e in lines if e.startswith("sepjax: strike: wall, at t = "))
    assert f"{wall[0]['side']} side" in wall_line and "tube station x = " in wall_line
    assert err[-1].startswith("sepjax: failed separation (status strike)")


def test_the_same_config_writes_bit_identical_files(tmp_path):
    runs = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert cli.main(["simulate", "--out", str(out), *SHORT, "--no-plots"]) == 0
        runs.append(out)
    for name in ("summary.json", "config.toml"):
        assert (runs[0] / name).read_bytes() == (runs[1] / name).read_bytes(), name
    a, b = np.load(runs[0] / "trajectory.npz"), np.load(runs[1] / "trajectory.npz")
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_version_and_a_sweep_with_nothing_to_sweep(tmp_path, capsys):
    from sepjax import __version__

    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"sepjax {__version__}"
    assert cli.main(["sweep", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "nothing to sweep" in err and "--grid" in err and "--samples" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_a_stable_but_coarse_step_warns_and_check_dt_compares_dt_with_half_of_it(
    tmp_path, capsys, monkeypatch
):
    from conftest import make_params

    from sepjax import metrics as mx
    from sepjax.stability import coarse_step

    assert coarse_step(make_params()) is None  # the default step resolves the contact
    msg = coarse_step(make_params("sim.dt=1e-2", 'sim.contact="hard"', "sim.save_every=1"))
    assert msg.startswith("sim.dt = 0.01 s is stable but coarse: ω·dt = 1.58")
    assert "sim.dt <= 0.0016 s" in msg and "\n" not in msg
    monkeypatch.chdir(tmp_path)
    argv = [
        "simulate",
        "--check-dt",
        "--set",
        "sim.dt=2e-3",
        "--set",
        "sim.duration=0.7",
        "--set",
        "launch.time=0.05",
        "--set",
        'sim.contact="hard"',
    ]
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    warning = [e for e in err.splitlines() if e.startswith("sepjax: warning: sim.dt = 0.002 s")]
    assert len(warning) == 1
    rows = {line.split()[0]: line.split() for line in out.splitlines()}
    assert rows["metric"][1:] == ["dt", "=", "0.002", "s", "dt/2", "=", "0.001", "s", "change"]
    for k in mx.SCALARS:  # dt's value, dt/2's value, the change in percent
        assert rows[k][3].endswith("%") and float(rows[k][1]) > 0 and float(rows[k][2]) > 0, k
    assert rows["status"][1:] == ["ok", "ok"] and "largest change" in out
    assert list(tmp_path.iterdir()) == []  # --check-dt writes nothing


def test_the_compilation_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    for var in ("SEPJAX_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR", "XDG_CACHE_HOME"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert common.cache_dir() == tmp_path / ".cache" / "sepjax" / "xla"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert common.cache_dir() == tmp_path / "xdg" / "sepjax" / "xla"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert common.cache_dir() == tmp_path / "jax"
    monkeypatch.setenv("SEPJAX_CACHE_DIR", str(tmp_path / "mine"))
    assert common.cache_dir() == tmp_path / "mine"
    for off in ("", "off", "OFF", "0", "none"):
        monkeypatch.setenv("SEPJAX_CACHE_DIR", off)
        assert common.cache_dir() is None


# Runs `sepjax trim --json` and prints the persistent cache's hits and misses.
_COUNT_CACHE = """
import collections, sys, jax
from sepjax.commands import cli, common
seen = collections.Counter()
jax.monitoring.register_event_listener(lambda event, **kw: seen.update([event]))
cli.main(["trim", "--json"])
print("hits", seen["/jax/compilation_cache/cache_hits"],
      "misses", seen["/jax/compilation_cache/cache_misses"], file=sys.stderr)
"""


@pytest.mark.slow
def test_a_second_process_finds_its_programs_in_the_cache(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    # every program written, however fast it compiles, so the count below is exact
    env |= {
        "SEPJAX_CACHE_DIR": str(tmp_path / "xla"),
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
    }

    def run():
        out = subprocess.run(
            [sys.executable, "-c", _COUNT_CACHE],
            env=env,
            check=True,
            capture_output=True,
            text=True,
            timeout=120,
        )
        _, hits, _, misses = out.stderr.split()[-4:]
        return int(hits), int(misses)

    hits, misses = run()
    assert hits == 0 and misses > 0  # the trim solve compiled and was written
    assert len(list((tmp_path / "xla").iterdir())) == misses
    assert run() == (misses, 0)  # the second process reads every program back
    # switched off, nothing is written, not even to the default folder
    env |= {"SEPJAX_CACHE_DIR": "off", "HOME": str(tmp_path / "home")}
    env.pop("XDG_CACHE_HOME", None)
    subprocess.run(
        [sys.executable, "-m", "sepjax", "trim", "--json"],
        env=env,
        check=True,
        capture_output=True,
        timeout=120,
    )
    assert not (tmp_path / "home").exists()
