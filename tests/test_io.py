"""Output files are written atomically: a failed write leaves the old file and no litter."""

import pytest

from sepjax.io import atomic_write, write_text


def test_a_write_that_fails_midway_leaves_the_previous_file_intact(tmp_path):
    path = tmp_path / "summary.json"
    write_text(path, "old\n")

    def half(f):
        f.write(b"new, but only ha")
        raise KeyboardInterrupt  # as if the user pressed Ctrl-C mid-write

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, half)
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_a_completed_write_replaces_the_file(tmp_path):
    path = tmp_path / "x.txt"
    write_text(path, "a")
    write_text(path, "b")
    assert path.read_text() == "b"
