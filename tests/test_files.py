"""Atomic writes leave no temporary behind, whatever fails: an injected
ENOSPC, and a real full disk (a tiny tmpfs, where this machine lets the
tests mount one)."""

import os
import subprocess
import sys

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
    with pytest.raises(OSError, match="No space left on device: .*a.txt"):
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


def _shuffled_rowfile(path, n=50):
    import random

    from ahvctl.tools.runner import RowFile
    rows = RowFile(path, ["k", "c", "v"], {"x": 1})
    keys = [(k, c) for k in range(n) for c in ("b", "a")]
    random.Random(0).shuffle(keys)
    for k, c in keys:
        rows.append({"k": k, "c": c, "v": f"{k}, {c!r}"})   # quoted
    return rows


def test_rowfile_finish_sorts_in_runs_byte_identically(tmp_path,
                                                       monkeypatch):
    """A file longer than SORT_CHUNK rows is sorted in runs merged from
    disk: the same bytes as the sort in memory, the same rows returned,
    no run left behind."""
    from ahvctl.tools import runner

    def key(r):
        return int(r["k"]), r["c"]
    whole = _shuffled_rowfile(tmp_path / "whole" / "r.csv")
    expected = whole.finish(key)
    monkeypatch.setattr(runner, "SORT_CHUNK", 7)
    runs = _shuffled_rowfile(tmp_path / "runs" / "r.csv")
    assert runs.finish(key) == expected
    assert (tmp_path / "runs" / "r.csv").read_bytes() == \
        (tmp_path / "whole" / "r.csv").read_bytes()
    assert [(int(r["k"]), r["c"]) for r in expected] == sorted(
        (k, c) for k in range(50) for c in ("a", "b"))
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [
        "r.csv", "r.csv.config.json"]
    assert runs.finish(key, rows=False) is None


def test_rowfile_finish_in_runs_leaves_nothing_on_a_full_disk(
        tmp_path, monkeypatch):
    from ahvctl.tools import runner

    monkeypatch.setattr(runner, "SORT_CHUNK", 7)
    rows = _shuffled_rowfile(tmp_path / "r.csv")
    before = (tmp_path / "r.csv").read_bytes()

    def full_disk(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(files.os, "replace", full_disk)
    with pytest.raises(OSError, match="No space left on device: .*r.csv"):
        rows.finish(lambda r: int(r["k"]))
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "r.csv", "r.csv.config.json"]
    assert (tmp_path / "r.csv").read_bytes() == before


# -- a real full disk: a tiny tmpfs -----------------------------------------

CLI = [sys.executable, "-m", "ahvctl.cli"]
ENV = dict(os.environ, MPLBACKEND="Agg")
PAGE = os.sysconf("SC_PAGE_SIZE")


@pytest.fixture
def tmpfs(tmp_path):
    """``mount(size)``: a tmpfs of ``size`` bytes mounted in tmp_path (and
    ``mount.resize(size)``: more room, as if the disk were cleared);
    unmounted afterwards.  Skipped where mounting is not allowed."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    point = tmp_path / "tiny"
    point.mkdir()
    mounted = []

    def mount(size):
        res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}",
                              "tmpfs", str(point)], capture_output=True,
                             text=True)
        if res.returncode:
            pytest.skip("this machine does not allow mounting a tmpfs: "
                        f"{res.stderr.strip()}")
        mounted.append(point)
        return point

    def resize(size):
        subprocess.run(["mount", "-o", f"remount,size={size}", str(point)],
                       check=True, capture_output=True)
    mount.resize = resize
    yield mount
    if mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True)


def _run(args, out):
    return subprocess.run(CLI + args + ["--out", str(out)], env=ENV,
                          capture_output=True, text=True, timeout=300)


def _full_disk_error(res, name):
    assert res.returncode == 1, res.stderr[-800:]
    assert "Traceback" not in res.stderr and "Exception" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("ahvctl: error: [Errno 28] No space left on "
                           "device: "), last
    assert name in last, last


def _temporaries(root):
    return [p for p in root.rglob("*") if ".tmp" in p.name]


MC = ["montecarlo", "--samples", "60", "--t-final", "2", "--seed", "1",
      "--controllers", "ndobc,baseline", "--jobs", "1"]


@pytest.mark.slow
def test_a_full_disk_during_the_final_sort(tmp_path, tmpfs):
    """montecarlo on a tmpfs with room for its rows but not for the sorted
    copy: one line naming montecarlo.csv, no temporary left, every row
    kept; with room again, --resume gives the files of a study run
    elsewhere, byte for byte, and leaves no temporary either."""
    ref = tmp_path / "ref"
    assert _run(MC, ref).returncode == 0
    rows = (ref / "montecarlo.csv").stat().st_size
    pages = -(-rows // PAGE)
    # the rows, the configuration and the lock fit; a second copy does not
    point = tmpfs((pages + 3) * PAGE)
    out = point / "mc"
    res = _run(MC, out)
    _full_disk_error(res, "montecarlo.csv")
    assert _temporaries(point) == []
    assert sorted((out / "montecarlo.csv").read_text().splitlines()) == \
        sorted((ref / "montecarlo.csv").read_text().splitlines())
    assert not (out / "summary.json").exists()
    tmpfs.resize("8m")
    res = _run(MC + ["--resume"], out)
    assert res.returncode == 0, res.stderr[-800:]
    for name in ("montecarlo.csv", "montecarlo.csv.config.json",
                 "summary.json"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    assert _temporaries(point) == []


SWEEP = ["sweep", "--samples", "40", "--t-final", "2", "--controllers",
         "ndobc", "--jobs", "2"]


@pytest.mark.slow
def test_a_full_disk_during_the_runs(tmp_path, tmpfs):
    """A sweep filling a tmpfs with its rows and traces: one line naming
    the file it could not write, no temporary left; with room again,
    --resume completes it byte-identical to a sweep run elsewhere."""
    point = tmpfs("64k")
    out = point / "sweep"
    res = _run(SWEEP, out)
    _full_disk_error(res, str(out))
    assert _temporaries(point) == []
    tmpfs.resize("8m")
    res = _run(SWEEP + ["--resume"], out)
    assert res.returncode == 0, res.stderr[-800:]
    assert _temporaries(point) == []
    ref = tmp_path / "ref"
    assert _run(SWEEP, ref).returncode == 0
    assert (out / "sweep.csv").read_bytes() == \
        (ref / "sweep.csv").read_bytes()
    names = sorted(p.name for p in (ref / "traces").iterdir())
    assert sorted(p.name for p in (out / "traces").iterdir()) == names
    for name in names:
        assert (out / "traces" / name).read_bytes() == \
            (ref / "traces" / name).read_bytes()
