"""sepjax calibrate: parsing, the trim hold, and recovery of known parameters."""

import json

import numpy as np
import pytest
from conftest import SHORT, make_params

from sepjax import trim
from sepjax.case import prepare
from sepjax.commands import calibrate as cal
from sepjax.commands import cli
from sepjax.commands.reproduce import regions
from sepjax.config import Config, ConfigError
from sepjax.integrate import simulate
from sepjax.metrics import summary

TRUE = {"sub.nose_lift_slope": 3.0, "uuv.cmq": -0.5}


def _targets(tmp_path):
    """Hard-mode targets from the simulator itself at the TRUE values."""
    vals = {}
    for k in (2.5e5, 1e6):
        p = make_params(
            *SHORT,
            'sim.contact="hard"',
            f"gaskets.stiffness={k}",
            *(f"{key}={v}" for key, v in TRUE.items()),
        )
        s = summary(simulate(p).metrics, p)
        vals[k] = (
            s["pitch_sub_deg"],
            s["peak_load_N"],
            regions(np.asarray(s["max_compression_left_mm"]))[2],
            s["pitch_uuv_deg"],
        )
    text = f"""
[calibrate]
free = {{ "sub.nose_lift_slope" = [2.0, 4.0], "uuv.cmq" = [-1.0, -0.1] }}
screen = 4
starts = 1
max_iterations = 12
[[target]]
set = {{ "gaskets.stiffness" = 2.5e5 }}
metric = "pitch_sub_deg"
value = {vals[2.5e5][0]!r}
sigma = {0.01 * vals[2.5e5][0]!r}
[[target]]
set = {{ "gaskets.stiffness" = 2.5e5 }}
metric = "table3.left.top_mm"
value = {vals[2.5e5][2]!r}
sigma = {0.01 * vals[2.5e5][2]!r}
[[target]]
set = {{ "gaskets.stiffness" = 2.5e5 }}
metric = "pitch_uuv_deg"
value = {vals[2.5e5][3]!r}
sigma = {0.01 * vals[2.5e5][3]!r}
[[target]]
set = {{ "gaskets.stiffness" = 1e6 }}
metric = "peak_load_N"
value = {vals[1e6][1]!r}
sigma = {0.01 * vals[1e6][1]!r}
[[constraint]]
metric = "peak_load_N"
greater = {{ "gaskets.stiffness" = 1e6 }}
than = {{ "gaskets.stiffness" = 2.5e5 }}
sigma = 100
"""
    path = tmp_path / "targets.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_recovers_two_parameters_from_targets_it_generated(tmp_path):
    path = _targets(tmp_path)
    cfg = Config.load(None, list(SHORT))
    spec = cal.load(path)
    assert len(spec.cases) == 2  # the constraint's cases are the targets' cases
    fitted = cal.run(cfg, spec, progress=False, block=4)
    result = fitted.record
    for key, want in TRUE.items():  # the hard finish reached them to 1e-14 here
        assert result["params"][key] == pytest.approx(want, rel=1e-3), result["params"]
    assert result["constraints"][0]["holds_hard"]
    out = tmp_path / "out"
    cal.write(out, cfg, spec, fitted, plots=True)
    assert cal.report(fitted, out).endswith(f"wrote {out}/ (fit.json, calibrated.toml, fit.png)")
    fit = json.loads((out / "fit.json").read_text())
    assert set(fit["params"]) == set(TRUE) and np.isfinite(fit["jacobian_condition_number"])
    assert (out / "fit.png").stat().st_size > 0
    # calibrated.toml, rerun in hard mode, gives the fitted hard-mode values.
    t = fit["targets"][0]
    over = [f"{k}={v}" for k, v in t["set"].items()] + ['sim.contact="hard"']
    p, _ = prepare(Config.load(out / "calibrated.toml", over))
    np.testing.assert_allclose(
        summary(simulate(p).metrics, p)["pitch_sub_deg"], t["hard"], rtol=1e-9
    )


FIRST_PRELOAD = {"gaskets.first": 0.18, "gaskets.preload": 8e-4}


@pytest.mark.slow
def test_the_hard_finish_recovers_hard_mode_truth_a_smooth_fit_misses(tmp_path):
    """Hard-mode targets at a known gasket layout (first height and preload: Table 3's
    levers, no trim coupling): the smooth refinement stops at the smooth optimum,
    biased against hard data; the hard finish ends within 1 % of the truth."""
    from sepjax.commands.reproduce import REGIONS

    p = make_params(*SHORT, 'sim.contact="hard"', *(f"{k}={v}" for k, v in FIRST_PRELOAD.items()))
    s = summary(simulate(p).metrics, p)
    right = regions(np.asarray(s["max_compression_right_mm"]))
    left = regions(np.asarray(s["max_compression_left_mm"]))
    targets = {"pitch_sub_deg": s["pitch_sub_deg"], "peak_load_N": s["peak_load_N"]}
    targets |= {f"table3.right.{r}_mm": v for r, v in zip(REGIONS, right)}
    targets |= {f"table3.left.{r}_mm": v for r, v in zip(REGIONS, left)}
    text = [
        "[calibrate]",
        'free = { "gaskets.first" = [0.05, 0.40], "gaskets.preload" = [0.0002, 0.0015] }',
        "screen = 4",
        "starts = 1",
        "max_iterations = 12",
    ]
    for metric, v in targets.items():
        text += ["[[target]]", f'metric = "{metric}"', f"value = {v!r}", f"sigma = {0.01 * v!r}"]
    path = tmp_path / "targets.toml"
    path.write_text("\n".join(text) + "\n")
    result = cal.run(Config.load(None, list(SHORT)), cal.load(path), progress=False, block=4)
    result = result.record
    for key, want in FIRST_PRELOAD.items():
        assert result["params"][key] == pytest.approx(want, rel=1e-2), result["params"]
    ph = result["phases"]
    assert result["result_phase"] == "hard finish"
    assert ph["hard_finish"]["cost_hard"] < ph["smooth_refinement_best_cost_hard"]
    assert result["cost_hard"] == pytest.approx(ph["cost_hard_full_run"]["hard finish"])


@pytest.mark.slow
def test_hold_keeps_table2_trim_while_other_keys_move_it():
    p = make_params("uuv.speed=1.0", "tube.x=0.3")
    t0 = trim.solve(p)
    assert abs(float(t0.thrust) - 40.42) > 5 and abs(float(t0.elevator_moment) - 4470.44) > 500
    hold = {
        "thrust": (40.42, "uuv.cd[0]", 0.0, 1.0),
        "elevator_moment": (4470.44, "uuv.cm[0]", -np.inf, np.inf),
    }
    held = cal.hold_trim(p, hold)
    t = trim.solve(held)
    np.testing.assert_allclose(
        [float(t.thrust), float(t.elevator_moment)], [40.42, 4470.44], rtol=1e-9
    )
    # A bound on the re-solved key wins: the trim then misses, and says so.
    bounded = cal.hold_trim(p, {"elevator_moment": (4470.44, "uuv.cm[0]", -0.01, 0.01)})
    assert abs(float(np.asarray(bounded.uuv.cm)[0])) <= 0.01 + 1e-15
    assert abs(float(trim.solve(bounded).elevator_moment) - 4470.44) > 100


@pytest.mark.parametrize(
    "text, words",
    [
        (
            '[calibrate]\nfree = { "sub.nope" = [0, 1] }\n[[target]]\nmetric="pitch_sub_deg"\nvalue=1',
            "sub.nope",
        ),
        (
            '[calibrate]\nfree = { "sub.radius" = [0.3, 0.2] }\n[[target]]\nmetric="pitch_sub_deg"\nvalue=1',
            "low < high",
        ),
        (
            '[calibrate]\nfree = { "uuv.cm" = [0, 1] }\n[[target]]\nmetric="pitch_sub_deg"\nvalue=1',
            "uuv.cm[i]",
        ),
        (
            '[calibrate]\nfree = { "sub.radius" = [0.2, 0.3] }\n[[target]]\nmetric="pitch"\nvalue=1',
            "must be one of",
        ),
        (
            '[calibrate]\nfree = { "sub.radius" = [0.2, 0.3] }\ntie = { "tube.radius" = ["sub.mass", 0.02] }\n'
            '[[target]]\nmetric="pitch_sub_deg"\nvalue=1',
            "free keys",
        ),
        ('[calibrate]\nfree = { "sub.radius" = [0.2, 0.3] }\n', "at least one [[target]]"),
    ],
)
def test_bad_targets_are_one_line_naming_the_problem(tmp_path, text, words, capsys):
    path = tmp_path / "t.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=None) as e:
        cal.load(path)
    assert words in str(e.value) and "\n" not in str(e.value)
    assert cli.main(["calibrate", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]
    assert not (tmp_path / "o").exists()
