"""``sepjax reproduce`` on a shortened run: every file, Table 3's layout, the report."""

import csv

import numpy as np
from conftest import SHORT

from sepjax import cli, reproduce

SETS = [a for s in SHORT for a in ("--set", s)]
FIGURES = ["fig08_compression.png", "fig09_forces.png", "fig10_sub_motion.png",
           "fig11_uuv_motion.png", "fig12_max_compression.png", "fig13_sub_lateral.png",
           "fig14_forces.png"]  # fmt: skip


def test_regions_split_bottom_middle_top_as_the_issue_says():
    v = np.arange(10.0)  # groups of 3, 4, 3
    assert reproduce.regions(v) == (1.0, 4.5, 8.0)


def test_reproduce_writes_every_file(tmp_path):
    out = tmp_path / "paper"
    assert cli.main(["reproduce", *SETS, "--out", str(out)]) == 0
    for name in ["summary.csv", "table3.csv", "report.md", *FIGURES]:
        assert (out / name).stat().st_size > 0, name
    summary = list(csv.DictReader(open(out / "summary.csv")))
    assert [(r["case"], int(r["count"]), float(r["stiffness"])) for r in summary] == [
        (c, n, k) for c, n, k in reproduce.CASES]  # fmt: skip
    assert all(r["status"] == "ok" for r in summary)
    t3 = list(csv.DictReader(open(out / "table3.csv")))
    assert list(t3[0]) == ["side", "count", "stiffness", "bottom_mm", "middle_mm", "top_mm"]
    assert [(r["side"], int(r["count"])) for r in t3] == [
        (s, n) for n in (10, 20, 40) for s in ("left", "right")]  # fmt: skip
    # every gasket of the bottom third still carries at least the preload
    assert all(float(r["bottom_mm"]) >= 0.5 - 1e-9 for r in t3)
    report = (out / "report.md").read_text()
    assert (
        "Table 3" in report
        and report.count("| **holds** |") + report.count("| **does not hold** |") == 11
    )
