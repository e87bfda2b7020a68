"""Figures carry their physical limits and do not magnify noise (checked by content)."""

import numpy as np
import pytest
from conftest import make_params

from sepjax.output import plots as pl


@pytest.fixture(scope="module")
def arrays():
    """A synthetic stage 1 → 2 → 3 record of a 4-gasket layout (the figures only draw it)."""
    s = 60
    t = np.linspace(0.0, 0.6, s)
    q = np.zeros((s, 6))
    q[:, 3] = 0.9 + np.clip(t - 0.1, 0, None) * 5.0  # x_s
    q[:, 4] = 0.01 * np.sin(10 * t)  # y_s
    stage = np.where(t < 0.1, 1, np.where(t < 0.45, 2, 3)).astype(np.int8)
    comp = np.abs(np.sin(np.outer(t, np.arange(1, 5)))) * 5e-3
    return {
        "t": t,
        "q": q,
        "stage": stage,
        "compression_left": comp,
        "compression_right": comp,
        "force_left": 1e3 * t,
        "force_right": 2e3 * t,
    }


def _hlines(ax) -> list[float]:
    return [
        line.get_ydata()[0]
        for line in ax.get_lines()
        if len(set(line.get_ydata())) == 1 and line.get_linestyle() == ":"
    ]


def test_motion_draws_the_walls_and_the_tube_exit(arrays, tmp_path):
    p = make_params("gaskets.count=4")
    fig = pl.motion(arrays, p, tmp_path / "motion.png")
    gap = 1e3 * float(p.tube.radius - p.sub.radius)
    y_s, x_s = fig.axes[4], fig.axes[3]
    assert sorted(_hlines(y_s)) == pytest.approx([-gap, gap])
    assert _hlines(x_s) == pytest.approx([float(p.tube.length)])


def test_compression_draws_the_preload_and_the_allowable_compression(arrays, tmp_path):
    p = make_params("gaskets.count=4")
    fig = pl.compression(arrays, p, tmp_path / "compression.png")
    want = [1e3 * float(p.gaskets.preload), 1e3 * float(p.natural_length)]
    for ax in fig.axes[:2]:
        assert sorted(_hlines(ax)) == pytest.approx(want)
    assert want[1] == pytest.approx(20.5)  # a 20 mm radial gap and 0.5 mm of preload


def test_sweep_plots_use_a_log_stiffness_axis_and_do_not_magnify_a_flat_metric(tmp_path):
    from sepjax.metrics import SCALARS

    ks = [2.5e5, 5e5, 1e6]
    table = []
    for i, k in enumerate(ks):
        row = {m: 1.0 + 0.1 * i for m in SCALARS}
        row["exit_time_s"] = 0.9127 + 0.0002 * i  # a 0.04 % spread
        table.append({"gaskets.stiffness": k, **row, "status": "ok"})
    fig = pl.sweep_plots(tmp_path, ["gaskets.stiffness"], table, list(SCALARS))
    axes = {ax.get_ylabel(): ax for ax in fig["gaskets.stiffness"].axes}
    exit_ax = axes["exit time [s]"]
    assert exit_ax.get_xscale() == "log"
    lo, hi = exit_ax.get_ylim()
    assert hi - lo == pytest.approx(pl.FLAT_SPAN * 0.9131, rel=1e-9)  # 0.5 % of the value
    assert any("spread 0.044 %" in t.get_text() for t in exit_ax.texts)
    pitch_ax = axes["sub-vehicle peak pitch [deg]"]
    assert not pitch_ax.texts and pitch_ax.yaxis.get_major_formatter().get_useOffset() is False


def test_the_papers_tube_motion_figures_draw_the_walls(arrays, tmp_path):
    from types import SimpleNamespace

    from sepjax import kinematics as kin
    from sepjax.output import paper_plots

    p = make_params("gaskets.count=4")
    y = np.zeros((len(arrays["t"]), kin.N_STATE))
    y[:, :6] = arrays["q"]  # the positions first (kinematics.positions)
    tr = SimpleNamespace(
        t=arrays["t"][None],
        y=y[None],
        stage=arrays["stage"][None],
        compression_left=arrays["compression_left"][None],
        compression_right=arrays["compression_right"][None],
        force_left=arrays["force_left"][None],
        force_right=arrays["force_right"][None],
    )
    res = SimpleNamespace(trajectory=tr)
    cases = [("1", 4, 5e5)]
    fig = paper_plots.motion(
        tmp_path,
        res,
        cases,
        [0],
        *paper_plots.SUB[:2],
        "fig10.png",
        paper_plots.SUB[2],
        in_tube=True,
        params=p,
    )
    gap = 1e3 * float(p.tube.radius - p.sub.radius)
    axes = dict(zip(paper_plots.SUB[0], fig.axes))
    assert sorted(_hlines(axes["y_s"])) == pytest.approx([-gap, gap])
    assert _hlines(axes["x_s"]) == pytest.approx([float(p.tube.length)])
