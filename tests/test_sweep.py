"""``sepjax sweep``: grids, Monte Carlo draws, exact CSV, resume."""

import csv
import json

import pytest
from conftest import SHORT

from sepjax import batch
from sepjax.commands import cli, sweep
from sepjax.config import Config
from sepjax.output import plots

SETS = [a for s in SHORT for a in ("--set", s)]


def _rows(path):
    return list(csv.DictReader(open(path)))


@pytest.mark.slow
def test_grid_sweep_writes_the_product_grid_in_full_precision(tmp_path):
    out = tmp_path / "grid"
    argv = [
        "sweep",
        *SETS,
        "--grid",
        "gaskets.stiffness=2.5e5,1e6",
        "--grid",
        "gaskets.count=10,20",
        "--chunk",
        "2",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    rows = _rows(out / "sweep.csv")
    assert len(rows) == 4
    assert list(rows[0])[:2] == ["gaskets.stiffness", "gaskets.count"]
    assert set(sweep.METRIC_KEYS) <= set(rows[0])
    assert all(r["status"] == "ok" for r in rows)
    # the row for (1e6, 20) equals a single `sepjax simulate` of that point
    single = tmp_path / "single"
    assert (
        cli.main(
            [
                "simulate",
                *SETS,
                "--set",
                "gaskets.stiffness=1e6",
                "--set",
                "gaskets.count=20",
                "--out",
                str(single),
                "--no-plots",
            ]
        )
        == 0
    )
    s = json.loads((single / "summary.json").read_text())
    r = rows[3]
    assert float(r["gaskets.stiffness"]) == 1e6 and int(r["gaskets.count"]) == 20
    for k in ("pitch_sub_deg", "peak_load_N", "exit_time_s"):
        assert float(r[k]) == pytest.approx(s[k], rel=1e-12), k
    for key in ("gaskets_stiffness", "gaskets_count"):
        assert (out / f"sweep_{key}.png").stat().st_size > 0
    figs = plots.sweep_plots(
        tmp_path, ["gaskets.stiffness", "gaskets.count"], rows, sweep.METRIC_KEYS
    )
    by_count = figs["gaskets.count"].axes
    shown = [ax for ax in by_count if ax.get_visible()]
    assert len(shown) == len(sweep.METRIC_KEYS)  # every metric has its panel
    bottom = [ax for ax in shown if ax.get_xlabel()]  # each column's lowest panel
    assert [ax.get_xlabel() for ax in bottom] == ["gaskets.count"] * 4
    assert all(float(x).is_integer() for x in bottom[0].get_xticks())
    assert by_count[0].get_ylabel() == "sub-vehicle peak pitch [deg]"
    # one series per stiffness, each through its two counts
    assert [line.get_label() for line in by_count[0].lines] == [
        "gaskets.stiffness = 250000",
        "gaskets.stiffness = 1e+06",
    ]
    assert all(len(line.get_xdata()) == 2 for line in by_count[0].lines)
    by_k = [ax for ax in figs["gaskets.stiffness"].axes if ax.get_xlabel()]
    assert [ax.get_xlabel() for ax in by_k] == ["gaskets.stiffness [N/m]"] * 4
    assert by_k[0].get_xscale() == "log"


@pytest.mark.slow
def test_monte_carlo_sweep_and_resume(tmp_path):
    out = tmp_path / "mc"
    argv = [
        "sweep",
        *SETS,
        "--samples",
        "5",
        "--vary",
        "uuv.speed=uniform:0.8:1.2",
        "--vary",
        "launch.force=normal:145600:2000",
        "--seed",
        "3",
        "--chunk",
        "2",
        "--out",
        str(out),
        "--no-plots",
    ]
    assert cli.main(argv) == 0
    full = _rows(out / "sweep.csv")
    assert len(full) == 5 and len({r["uuv.speed"] for r in full}) == 5
    # Drop the last chunk as if the run had been stopped, then resume.
    lines = (out / "sweep.csv").read_text().splitlines(keepends=True)
    (out / "sweep.csv").write_text("".join(lines[:3]))
    assert cli.main(["sweep", "--resume", str(out), "--chunk", "2", "--no-plots"]) == 0
    assert _rows(out / "sweep.csv") == full


@pytest.mark.slow
def test_a_grid_over_the_contact_mode_equals_one_sweep_per_mode_and_resumes(tmp_path, capsys):
    out = tmp_path / "both"
    argv = [
        "sweep",
        *SETS,
        "--grid",
        "gaskets.stiffness=5e4,1e6",
        "--grid",
        "sim.contact=hard,smooth",
        "--chunk",
        "2",
        "--out",
        str(out),
        "--no-plots",
    ]
    assert cli.main(argv) == 0
    assert "2 of 4 runs are not valid separations (2 strike" in capsys.readouterr().err
    rows = _rows(out / "sweep.csv")
    assert [(r["gaskets.stiffness"], r["sim.contact"]) for r in rows] == [
        ("50000.0", "hard"),
        ("50000.0", "smooth"),
        ("1000000.0", "hard"),
        ("1000000.0", "smooth"),
    ]
    # k_e = 5e4 lets the body reach the wall: a failed separation, not "ok".
    assert [r["status"] for r in rows] == ["strike", "strike", "ok", "ok"]
    fig = plots.sweep_plots(
        tmp_path, ["gaskets.stiffness", "sim.contact"], rows, sweep.METRIC_KEYS
    )["sim.contact"]
    failed = [line for line in fig.axes[0].lines if line.get_label().startswith("failed")]
    assert len(failed) == 1 and len(failed[0].get_xdata()) == 2  # the strikes are marked
    bottom = [ax for ax in fig.axes if ax.get_xlabel()]
    assert [t.get_text() for t in bottom[0].get_xticklabels()] == ["hard", "smooth"]
    assert all("wall" in r["strikes"].split(";") for r in rows[:2])
    assert [r["contact"] for r in rows] == ["hard", "smooth", "hard", "smooth"]
    cols = [*sweep.METRIC_KEYS, "contact", "status", "strikes"]
    for mode in ("hard", "smooth"):
        single = tmp_path / mode
        assert (
            cli.main(
                [
                    "sweep",
                    *SETS,
                    "--set",
                    f"sim.contact={mode}",
                    "--grid",
                    "gaskets.stiffness=5e4,1e6",
                    "--chunk",
                    "2",
                    "--out",
                    str(single),
                    "--no-plots",
                ]
            )
            == 0
        )
        want = [{c: r[c] for c in cols} for r in _rows(single / "sweep.csv")]
        assert [{c: r[c] for c in cols} for r in rows if r["sim.contact"] == mode] == want
    # Stopped after the first group (the hard points, rows 0 and 2), then resumed.
    lines = (out / "sweep.csv").read_text().splitlines(keepends=True)
    (out / "sweep.csv").write_text(lines[0] + lines[1] + lines[3])
    assert cli.main(["sweep", "--resume", str(out), "--chunk", "2", "--no-plots"]) == 0
    assert _rows(out / "sweep.csv") == rows


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--grid", "gaskets.stiffness=-1,2"], "gaskets.stiffness"),
        (["--grid", "gaskets.stiffness=1e6,-1"], "point 1 (gaskets.stiffness=-1)"),
        (["--grid", "sim.contact=hard,rigid"], "sim.contact"),
        (["--grid", "gasket.stiffness=1,2"], "unknown section [gasket]"),
        (["--samples", "3", "--vary", "uuv.speed=beta:1:2"], "must be uniform or normal"),
        (["--samples", "3"], "needs at least one --vary"),
        (
            ["--grid", "gaskets.count=10", "--samples", "2", "--vary", "uuv.speed=uniform:1:2"],
            "not both",
        ),
    ],
)
def test_bad_sweeps_get_one_line_and_exit_2(tmp_path, capsys, argv, message):
    assert cli.main(["sweep", *argv, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "x").exists()  # refused before any file is written


def test_a_grid_over_counts_is_one_batch_and_a_grid_over_slot_counts_is_not():
    cfg = Config.load(None, list(SHORT))
    plist = sweep.build(cfg, sweep.grid_points([("gaskets.count", [10, 20])]))
    assert [p.gaskets.max_count for p in plist] == [20, 20] and len(batch.groups(plist)) == 1
    plist = sweep.build(cfg, sweep.grid_points([("gaskets.max_count", [20, 30])]))
    assert [p.gaskets.max_count for p in plist] == [20, 30] and len(batch.groups(plist)) == 2
