"""Atomic file writes: a temporary file beside the target, then a rename.

The bottom layer of the application side: it imports only the package's version,
so the writers of runs, sweeps, figures and optimiser folders all share it.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: Path, write) -> None:
    """Call ``write(file)`` on a temporary file beside ``path`` and rename it into place.

    The file gets the mode an ordinary ``open`` would give (0666 less the
    umask), not ``mkstemp``'s 0600.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _record(path)


# Every folder sepjax writes into lists the names it wrote, so that ``--force``
# can remove exactly those (stale figures of another design) and nothing else.
MANIFEST = ".sepjax-written"
_recorded: set[tuple[str, str]] = set()


def _record(path: Path) -> None:
    key = (str(path.parent.resolve()), path.name)
    if key in _recorded:
        return
    manifest = path.parent / MANIFEST
    names = manifest.read_text().split("\n") if manifest.exists() else []
    if path.name not in names:
        with open(manifest, "a") as f:
            f.write(path.name + "\n")
    _recorded.add(key)


def clear_written(folder: Path) -> list[str]:
    """Delete the files sepjax wrote into ``folder`` (as its manifest lists
    them) and the manifest; anything else stays. Returns the names removed."""
    folder = Path(folder)
    manifest = folder / MANIFEST
    if not manifest.is_file():
        return []
    removed = []
    for name in dict.fromkeys(manifest.read_text().split("\n")):
        target = folder / name
        if name and "/" not in name and target.is_file() and not target.is_symlink():
            target.unlink()
            removed.append(name)
    manifest.unlink()
    root = str(folder.resolve())
    _recorded.difference_update({k for k in _recorded if k[0] == root})
    return removed


def write_text(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write(path, lambda f: f.write(text.encode()))


def write_json(path: Path, obj) -> None:
    """Write ``obj`` as indented JSON with a final newline, atomically."""
    write_text(path, json.dumps(obj, indent=2) + "\n")


# The layout of the result files (summary.json, result.json, fit.json,
# sensitivity.json): bumped when a key changes its meaning or goes away.
RECORD_FORMAT = 1


def with_header(record: dict) -> dict:
    """``record`` behind a ``"sepjax"`` entry: the version that wrote it and the format."""
    from sepjax import __version__

    rest = {k: v for k, v in record.items() if k != "sepjax"}
    return {"sepjax": {"version": __version__, "format": RECORD_FORMAT}} | rest


def write_record(path: Path, record: dict) -> None:
    """``write_json`` of a result file, with its ``with_header`` entry."""
    write_json(path, with_header(record))


def save_figure(fig, path: Path, *, dpi: int = 110) -> None:
    """Save a matplotlib figure as PNG atomically and close it."""
    import matplotlib.pyplot as plt

    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=dpi))
    plt.close(fig)
