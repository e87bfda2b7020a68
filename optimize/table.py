"""The table both optimisers end with: hard-mode J and the summary metrics an
engineer checks a design by, one column per design, in physical units (labels
and units from ``metrics.SCALAR_LABELS``)."""

from __future__ import annotations

from sepjax import metrics as mx

ROWS = (
    "objective",
    "pitch_sub_deg",
    "peak_load_N",
    "peak_gasket_force_N",
    "min_clearance_mm",
    "pitch_uuv_deg",
    "vibration_load_N",
    "exit_speed_mps",
)


def column(objective: float, summary: dict) -> dict:
    """One design's column, by row name (result.json's ``table``)."""
    return {"objective": objective} | {k: summary.get(k) for k in ROWS[1:]}


def _label(k: str) -> str:
    if k == "objective":
        return "hard-mode J"
    label, unit = mx.SCALAR_LABELS[k]
    return f"{label} [{unit}]"


def lines(cols: list[tuple[str, dict | None]]) -> list[str]:
    """The console table of the named columns (None: no such design, shown n/a)."""
    width = max(len(_label(k)) for k in ROWS) + 2
    out = [" " * width + "".join(f"{name:>15s}" for name, _ in cols)]
    for k in ROWS:
        cells = "".join(
            f"{'n/a' if c is None or c.get(k) is None else format(c[k], '.4g'):>15s}"
            for _, c in cols
        )
        out.append(f"{_label(k):{width}s}" + cells)
    return ["  " + line for line in out]


def constraint_lines(rows: list[dict]) -> list[str]:
    """One line per [design] limit: its value, whether it holds and whether it is active."""
    return [
        f"  design.{row['key']} = {row['limit']:g}: "
        f"{'n/a' if row['value'] is None else format(row['value'], '.4g')} "
        f"({'holds' if row['satisfied'] else 'VIOLATED'}, {'active' if row['active'] else 'slack'})"
        for row in rows
    ]
