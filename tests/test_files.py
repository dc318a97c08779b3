"""Atomic writes leave no temporary behind, whatever fails."""

import os

import pytest

from ahvctl.tools import files
from ahvctl.tools.files import write_atomic


def test_write_atomic_replaces_whole(tmp_path):
    path = tmp_path / "sub" / "a.txt"
    write_atomic(path, "old")
    write_atomic(path, "new")
    assert path.read_text() == "new"
    assert sorted(p.name for p in path.parent.iterdir()) == ["a.txt"]


def test_write_atomic_removes_its_temporary_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "a.txt"
    write_atomic(path, "old")

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(files.os, "replace", full_disk)
    with pytest.raises(OSError, match="No space"):
        write_atomic(path, "new")
    assert path.read_text() == "old"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_rowfile_finish_leaves_no_temporary(tmp_path, monkeypatch):
    from ahvctl.tools.runner import RowFile
    rows = RowFile(tmp_path / "r.csv", ["k", "v"], {"x": 1})
    for k in (2, 1):
        rows.append({"k": k, "v": k * 10})

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(files.os, "replace", full_disk)
    with pytest.raises(OSError):
        rows.finish(lambda r: int(r["k"]))
    assert not [p for p in tmp_path.iterdir() if p.suffix == ".tmp"]
    monkeypatch.undo()
    rows.finish(lambda r: int(r["k"]))
    assert (tmp_path / "r.csv").read_text().splitlines()[1:] == ["1,10",
                                                                 "2,20"]
