"""Hydrodynamic data from CFD tables (paper §3, MODEL.md §4.2, §4.6).

* UUV: C_L, C_D, C_M at a series of angles of attack, fitted by least squares
  to polynomials in α [rad] (ascending powers, as ``uuv.cl`` etc. take them).
* Sub-vehicle: the sectional normal-force coefficient c_n(α), interpolated at
  run time by a monotone (Fritsch–Butland) cubic Hermite: C¹, no overshoot
  between table points, and its gradient is finite and continuous everywhere.
  Outside the table's α range the end values are held.

Tables are CSV with a header row; lines starting with ``#`` are comments.
Errors are one line naming the file and the row.
"""

from __future__ import annotations

import csv
from pathlib import Path

import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from sepjax._pytree import Tree, pytree_dataclass, static

UUV_COLUMNS = ("alpha_deg", "cl", "cd", "cm")
SUB_COLUMNS = ("alpha_deg", "cn")


class TableError(ValueError):
    """A bad table; the message is one line naming the file and the row."""


def read_table(path, columns) -> dict[str, np.ndarray]:
    """The named columns of a CSV table as float arrays (any column order, extras ignored)."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise TableError(f"{path}: no such table") from None
    lines = [
        (i + 1, ln)
        for i, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        raise TableError(f"{path}: empty table (need a header row with {', '.join(columns)})")
    header_line, header = lines[0][0], next(csv.reader([lines[0][1]]))
    header = [h.strip() for h in header]
    missing = [c for c in columns if c not in header]
    if missing:
        raise TableError(
            f"{path}, row {header_line} (header): missing column(s) {', '.join(missing)}; "
            f"found {', '.join(header)}"
        )
    idx = [header.index(c) for c in columns]
    out = {c: [] for c in columns}
    for row_no, ln in lines[1:]:
        cells = next(csv.reader([ln]))
        for c, j in zip(columns, idx):
            cell = cells[j].strip() if j < len(cells) else ""
            try:
                v = float(cell)
            except ValueError:
                raise TableError(f"{path}, row {row_no}: {c} = {cell!r} is not a number") from None
            if not np.isfinite(v):
                raise TableError(f"{path}, row {row_no}: {c} = {cell!r} is not a finite number")
            out[c].append(v)
    arrays = {c: np.asarray(v, dtype=np.float64) for c, v in out.items()}
    alpha = arrays["alpha_deg"]
    rows = [r for r, _ in lines[1:]]
    _, first = np.unique(alpha, return_index=True)
    if len(first) < len(alpha):
        dup = sorted(set(range(len(alpha))) - set(first))[0]
        raise TableError(f"{path}, row {rows[dup]}: alpha_deg = {alpha[dup]:g} is repeated")
    return arrays


def fit(path, degree: int = 3) -> dict:
    """Least-squares polynomial fits of cl, cd, cm in α [rad]; coefficients ascending."""
    if not (isinstance(degree, int) and 0 <= degree <= 12):
        raise TableError(f"--degree = {degree!r}: must be an integer in [0, 12]")
    t = read_table(path, UUV_COLUMNS)
    n = len(t["alpha_deg"])
    if n < degree + 1:
        raise TableError(
            f"{path}, row {n + 1}: only {n} data rows; a degree-{degree} fit needs "
            f"at least {degree + 1}"
        )
    a = np.radians(t["alpha_deg"])
    out, rms = {}, {}
    for c in ("cl", "cd", "cm"):
        coef = np.polynomial.polynomial.polyfit(a, t[c], degree)
        out[c] = [float(x) for x in coef]
        resid = t[c] - np.polynomial.polynomial.polyval(a, coef)
        rms[c] = float(np.sqrt(np.mean(resid**2)))
    out["rms"] = rms
    return out


def pchip_slopes(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Fritsch–Butland slopes: monotone between points, 3-point ends."""
    h = np.diff(x)
    d = np.diff(y) / h
    m = np.zeros_like(y)
    if len(x) == 2:
        return np.full_like(y, d[0])
    for k in range(1, len(x) - 1):
        if d[k - 1] * d[k] > 0:
            w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
            m[k] = (w1 + w2) / (w1 / d[k - 1] + w2 / d[k])
    m[0] = _end_slope(h[0], h[1], d[0], d[1])
    m[-1] = _end_slope(h[-1], h[-2], d[-1], d[-2])
    return m


def _end_slope(h0, h1, d0, d1):
    """Non-centred three-point end slope, kept shape-preserving (as in PCHIP)."""
    e = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
    if np.sign(e) != np.sign(d0):
        return 0.0
    if np.sign(d0) != np.sign(d1) and abs(e) > abs(3 * d0):
        return 3 * d0
    return e


@pytree_dataclass
class CnTable(Tree):
    """c_n(α) nodes: α [rad] ascending, values, Hermite slopes; ``source`` is the CSV path."""

    alpha: ArrayLike  # (m,)
    cn: ArrayLike  # (m,)
    slope: ArrayLike  # (m,)
    source: str = static("")

    @classmethod
    def load(cls, path) -> CnTable:
        t = read_table(path, SUB_COLUMNS)
        if len(t["alpha_deg"]) < 2:
            raise TableError(f"{path}: needs at least 2 data rows")
        order = np.argsort(t["alpha_deg"])
        a = np.radians(t["alpha_deg"][order])
        cn = t["cn"][order]
        return cls(a, cn, pchip_slopes(a, cn), str(Path(path).resolve()))

    def __call__(self, alpha):
        """c_n at α [rad] (any shape); C¹ in α."""
        a, y, m = (jnp.asarray(v) for v in (self.alpha, self.cn, self.slope))
        x = jnp.clip(alpha, a[0], a[-1])
        k = jnp.clip(jnp.searchsorted(a, x, side="right") - 1, 0, a.shape[0] - 2)
        h = a[k + 1] - a[k]
        t = (x - a[k]) / h
        t2, t3 = t * t, t * t * t
        return (
            (2 * t3 - 3 * t2 + 1) * y[k]
            + (t3 - 2 * t2 + t) * h * m[k]
            + (-2 * t3 + 3 * t2) * y[k + 1]
            + (t3 - t2) * h * m[k + 1]
        )


def default_law_table(crossflow_cd: float, step_deg: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The default cross-flow law as a table: c_n = C_dc sin α |sin α| on [−180°, 180°]."""
    a = np.arange(-180.0, 180.0 + step_deg / 2, step_deg)
    s = np.sin(np.radians(a))
    return a, crossflow_cd * s * np.abs(s)
