"""Output files are written atomically: a failed write leaves the old file and no litter."""

import pytest

from sepjax.output.files import MANIFEST, atomic_write, clear_written, write_text


def test_a_write_that_fails_midway_leaves_the_previous_file_intact(tmp_path):
    path = tmp_path / "summary.json"
    write_text(path, "old\n")

    def half(f):
        f.write(b"new, but only ha")
        raise KeyboardInterrupt  # as if the user pressed Ctrl-C mid-write

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, half)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST, "summary.json"]


def test_a_completed_write_replaces_the_file(tmp_path):
    path = tmp_path / "x.txt"
    write_text(path, "a")
    write_text(path, "b")
    assert path.read_text() == "b"


def test_written_files_honour_the_umask(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        write_text(tmp_path / "a.txt", "a")
        os.umask(0o077)
        write_text(tmp_path / "b.txt", "b")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "b.txt").stat().st_mode & 0o777 == 0o600


def test_clearing_removes_what_sepjax_wrote_and_nothing_else(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "sub").mkdir()
    for name in ("motion.png", "summary.json", "motion.png"):  # rewritten: listed once
        write_text(tmp_path / name, "x")
    assert (tmp_path / MANIFEST).read_text().split() == ["motion.png", "summary.json"]
    (tmp_path / "summary.json").unlink()  # a listed file already gone is no error
    assert clear_written(tmp_path) == ["motion.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt", "sub"]
    assert clear_written(tmp_path) == []  # no manifest: nothing to do
    write_text(tmp_path / "motion.png", "y")  # recorded again after a clear
    assert (tmp_path / MANIFEST).read_text().split() == ["motion.png"]


def test_a_result_file_opens_with_the_version_and_format_that_wrote_it(tmp_path):
    import json

    from sepjax import __version__
    from sepjax.output.files import RECORD_FORMAT, write_record

    path = tmp_path / "summary.json"
    write_record(path, {"sepjax": {"version": "stale"}, "pitch_sub_deg": 2.5, "valid": True})
    got = json.loads(path.read_text())
    assert list(got) == ["sepjax", "pitch_sub_deg", "valid"]
    assert got["sepjax"] == {"version": __version__, "format": RECORD_FORMAT}
    assert got["pitch_sub_deg"] == 2.5 and got["valid"] is True
