"""Studies survive what users and machines do to them: a second study in
the same --out, kill -9 of the parent, torn rows, refused commands, too
many jobs (real subprocesses and signals)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from ahvctl.errors import InputError, InputTypeError
from ahvctl.studies.montecarlo import run_montecarlo
from ahvctl.tools.lock import LOCK_NAME, DirectoryLocked, lock_directory
from ahvctl.tools.runner import (
    ConfigMismatch,
    TornRowWarning,
    run_tasks,
    worker_count,
)

ENV = dict(os.environ, MPLBACKEND="Agg")
CLI = [sys.executable, "-m", "ahvctl.cli"]
MC = CLI + ["montecarlo", "--samples", "1500", "--t-final", "100",
            "--seed", "2", "--jobs", "2", "--controllers", "ndobc,baseline"]
SWEEP = CLI + ["sweep", "--samples", "24", "--seed", "3", "--t-final", "30",
               "--controllers", "ndobc,baseline", "--jobs", "2", "--engine",
               "interconnect"]


def wait_for_lines(path, n, proc, timeout=180):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists() and path.read_text().count("\n") > n:
            return
        assert proc.poll() is None, proc.communicate()[1].decode()[-800:]
        time.sleep(0.05)
    raise AssertionError("no rows appeared")


def group_left(pgid) -> list[str]:
    out = subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True)
    return out.stdout.split()


def rows_of(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# -- the output directory's lock -------------------------------------------

HOLDER = """
import sys, time
from ahvctl.tools.lock import lock_directory
with lock_directory(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(600)
"""


def test_lock_names_the_holder_and_ends_with_it(tmp_path):
    out = tmp_path / "out"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(out)],
                              stdout=subprocess.PIPE, env=ENV)
    try:
        assert holder.stdout.readline() == b"locked\n"
        with pytest.raises(DirectoryLocked, match=f"PID {holder.pid}") as e:
            with lock_directory(out, "study"):
                pass
        assert e.value.pid == holder.pid
        assert len(str(e.value).splitlines()) == 1
        # a study is refused before it writes anything
        with pytest.raises(DirectoryLocked, match="another montecarlo"):
            run_montecarlo(out, 2, t_final=2.0, jobs=1,
                           controllers=("ndobc",), progress=False)
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]
    finally:
        holder.kill()                   # kill -9: the kernel frees the lock
        holder.wait()
    with lock_directory(out) as held:
        assert (held / LOCK_NAME).read_text() == f"{os.getpid()}\n"
    assert not (out / LOCK_NAME).exists()       # removed on release


def test_a_refused_study_removes_the_directory_it_created(tmp_path):
    out = tmp_path / "new"
    with pytest.raises(RuntimeError):
        with lock_directory(out):
            (out / "traces").mkdir()
            raise RuntimeError("refused")
    assert not out.exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError):
        with lock_directory(kept):
            raise RuntimeError("refused")
    assert kept.exists()                # not ours to remove


@pytest.mark.slow
def test_second_montecarlo_refused_and_kill9_leaves_no_worker(tmp_path,
                                                            group_gone):
    """A second study into a running study's --out is refused in one line
    naming the holder's PID; kill -9 of the holder ends its workers within
    a few seconds and frees the directory; --resume then completes it."""
    part = tmp_path / "part"
    proc = subprocess.Popen(MC + ["--out", str(part)], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        wait_for_lines(part / "montecarlo.csv", 20, proc)
        second = subprocess.run(MC + ["--resume", "--out", str(part)],
                                env=ENV, capture_output=True, timeout=120)
        assert second.returncode == 1
        err = second.stderr.decode().strip().splitlines()
        assert len(err) == 1 and f"PID {proc.pid}" in err[0], err
        # still running: the parent and its two workers
        assert proc.poll() is None and len(group_left(proc.pid)) == 3
        proc.kill()                                # kill -9, the parent only
        proc.communicate(timeout=30)
        assert group_gone(proc.pid, grace=5)
    finally:
        if group_left(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    done = subprocess.run(MC + ["--resume", "--out", str(part)], env=ENV,
                          capture_output=True, timeout=900)
    assert done.returncode == 0, done.stderr.decode()[-800:]
    rows = rows_of(part / "montecarlo.csv")
    assert len(rows) == 3000
    assert len({(r["sample"], r["controller"]) for r in rows}) == 3000
    assert not (part / LOCK_NAME).exists()


@pytest.mark.slow
def test_kill9_of_a_sweep_leaves_no_worker(tmp_path, group_gone):
    part = tmp_path / "part"
    proc = subprocess.Popen(SWEEP + ["--out", str(part)], env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        wait_for_lines(part / "sweep.csv", 2, proc)
        assert len(group_left(proc.pid)) == 3
        proc.kill()
        proc.communicate(timeout=30)
        assert group_gone(proc.pid, grace=5)
    finally:
        if group_left(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    # the directory is free again
    with lock_directory(part):
        pass


# -- rows validated on resume ----------------------------------------------

@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("mc")
    run_montecarlo(out, 4, t_final=2.0, jobs=1,
                   controllers=("ndobc", "baseline"), progress=False)
    return out, (out / "montecarlo.csv").read_text()


def _resume(out):
    return run_montecarlo(out, 4, t_final=2.0, jobs=1,
                          controllers=("ndobc", "baseline"), progress=False,
                          resume=True)


def test_torn_rows_are_dropped_with_a_warning_and_rerun(finished):
    out, text = finished
    lines = text.splitlines(True)
    lines[-1] = lines[-1][:40] + "\n"      # cut mid-row, newline kept
    fields = lines[2].split(",")
    fields[10] = ""                       # an empty number
    lines[2] = ",".join(fields)
    lines.insert(4, lines[4])             # a repeated row
    (out / "montecarlo.csv").write_text("".join(lines))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _resume(out)
    torn = [str(w.message) for w in caught
            if issubclass(w.category, TornRowWarning)]
    path = out / "montecarlo.csv"
    assert any(f"{path} line 3:" in m and "does not parse" in m
               for m in torn), torn
    assert any(f"{path} line 6:" in m and "repeats" in m for m in torn)
    assert any(f"{path} line {len(lines)}:" in m and "fields" in m
               for m in torn)
    assert path.read_text() == text        # byte-identical after the rerun


def test_a_row_contradicting_the_design_is_refused(finished):
    out, text = finished
    lines = text.splitlines(True)
    fields = lines[3].split(",")
    fields[1] = repr(float(fields[1]) + 0.01)
    lines[3] = ",".join(fields)
    (out / "montecarlo.csv").write_text("".join(lines))
    try:
        with pytest.raises(ConfigMismatch, match=r"montecarlo.csv line 4: "
                           r"sample \d has"):
            _resume(out)
    finally:
        (out / "montecarlo.csv").write_text(text)


# -- jobs --------------------------------------------------------------------

def test_jobs_are_checked_and_capped():
    from ahvctl.sim.batch import simulate_batch

    for bad in (0, -1):
        with pytest.raises(InputError, match="jobs must be at least 1"):
            simulate_batch("nominal", "ndobc", np.zeros((2, 7)),
                           t_final=0.1, jobs=bad)
        with pytest.raises(InputError, match="jobs must be at least 1"):
            run_tasks(abs, [1, 2], lambda k, r: None, jobs=bad)
    with pytest.raises(InputTypeError, match="jobs must be"):
        simulate_batch("nominal", "ndobc", np.zeros((2, 7)), t_final=0.1,
                       jobs="2")
    cores = os.cpu_count() or 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # capped at the tasks: no warning
        assert worker_count(1000, cores) == cores
    with pytest.warns(RuntimeWarning, match=f"on {cores} cores"):
        assert worker_count(1000, 1000) == 1000
    assert worker_count(None, 1000) == cores


def test_killing_a_pool_waits_for_its_manager_thread():
    """Killed workers: the pool's manager thread has closed its pipes when
    _kill returns (else the interpreter's exit races it and prints
    "Exception ignored ... Bad file descriptor" after the study's
    message)."""
    from concurrent.futures import ProcessPoolExecutor

    from ahvctl.tools.runner import _kill

    pool = ProcessPoolExecutor(max_workers=2)
    futures = [pool.submit(time.sleep, 30) for _ in range(4)]
    time.sleep(0.5)
    manager = pool._executor_manager_thread
    assert manager.is_alive()
    _kill(pool)
    assert not manager.is_alive()
    assert all(f.done() for f in futures)


# -- a refused command leaves nothing --------------------------------------

def test_refused_commands_leave_nothing(tmp_path):
    env = dict(ENV, DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="2s")
    mc = tmp_path / "mc"
    cmd = CLI + ["montecarlo", "--samples", "2", "--t-final", "2",
                 "--controllers", "ndobc", "--scheduler",
                 "tcp://127.0.0.1:9", "--out", str(mc)]
    res = subprocess.run(cmd, env=env, capture_output=True, timeout=300)
    assert res.returncode == 1, res.stderr.decode()[-800:]
    assert res.stderr.decode().splitlines()[-1].startswith("ahvctl: error:")
    assert not mc.exists()
    # and the same command is not blocked by what a failure left
    res = subprocess.run(cmd, env=env, capture_output=True, timeout=300)
    assert b"not empty" not in res.stderr
    sw = tmp_path / "sweep"
    res = subprocess.run(CLI + ["sweep", "--samples", "2", "--engine",
                                "batch", "--sample-time", "0.015", "--out",
                                str(sw)], env=ENV, capture_output=True,
                         timeout=300)
    assert res.returncode == 1 and b"whole multiple" in res.stderr
    assert not sw.exists()


def test_a_malformed_scheduler_address_is_refused_by_name():
    """Before a Dask client is made (one that fails to start holds up the
    interpreter's exit for a minute)."""
    pytest.importorskip("distributed")
    for bad in ("abc", "tcp://x", "tcp://h:99999", "foo://x:1", "tcp://:"):
        t0 = time.time()
        with pytest.raises(InputError, match="is not a Dask scheduler "
                           "address .*; give tcp://HOST:PORT"):
            run_tasks(abs, [1], lambda k, r: None, scheduler=bad)
        assert time.time() - t0 < 5
    with pytest.raises(InputTypeError, match="scheduler must be"):
        run_tasks(abs, [1], lambda k, r: None, scheduler=8786)


# -- Ctrl-C while montecarlo draws its figures ----------------------------

@pytest.mark.slow
def test_ctrl_c_in_the_figure_stage(tmp_path):
    """SIGINT once the runs are done (summary written, figures being
    drawn): exit 130 with the one-line message of the runs, no traceback;
    --resume then draws the figures."""
    out = tmp_path / "mc"
    cmd = CLI + ["montecarlo", "--samples", "60", "--t-final", "2",
                 "--controllers", "ndobc", "--jobs", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.time() + 300
    while not (out / "summary.json").exists():
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == 130, err[-800:]
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("ahvctl: stopped by SIGINT after 60 of 60 tasks")
    assert "--resume" in last
    assert not (out / "end_errors.png").exists()
    res = subprocess.run(cmd + ["--resume"], env=ENV, capture_output=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr.decode()[-800:]
    assert (out / "end_errors.png").exists()


# -- memory estimated before allocating ------------------------------------

@pytest.mark.parametrize("args, hint", [
    (["simulate", "--scenario", "nominal", "--controller", "ndobc",
      "--t-final", "1e9"], "--t-final"),
    (["simulate", "--scenario", "nominal", "--controller", "ndobc",
      "--t-final", "150", "--dt", "1e-7"], "--dt"),
    (["montecarlo", "--samples", "1000000000", "--t-final", "2"],
     "--samples"),
    (["montecarlo", "--samples", "10000000", "--t-final", "20"],
     "--samples"),
    (["sweep", "--samples", "1000000000", "--t-final", "2"], "--samples"),
    (["reproduce", "--t-final", "1e9"], "--t-final"),
    (["ablation", "--t-final", "1e9"], "--t-final"),
])
def test_too_much_memory_is_refused_in_one_line(tmp_path, args, hint):
    out = ["--out", str(tmp_path / "out")] if args[0] != "simulate" else []
    t0 = time.time()
    res = subprocess.run(CLI + args + out, env=ENV, capture_output=True,
                         timeout=120)
    err = res.stderr.decode().strip().splitlines()
    assert res.returncode == 1, res.stderr.decode()[-800:]
    assert len(err) == 1 and "of memory" in err[0] and hint in err[0], err
    assert "Traceback" not in res.stderr.decode()
    assert time.time() - t0 < 60
    assert not (tmp_path / "out").exists()


def test_the_api_refuses_too_much_memory():
    from ahvctl.sim.batch import simulate_batch
    from ahvctl.studies.montecarlo import sample_perturbations
    from ahvctl.studies.sweep import box_samples
    from ahvctl.tools.memory import MemoryEstimateError

    with pytest.raises(MemoryEstimateError, match="of memory"):
        sample_perturbations(10**12)
    with pytest.raises(MemoryEstimateError, match="of memory"):
        box_samples(10**12)
    with pytest.raises(MemoryEstimateError, match="--t-final"):
        simulate_batch("nominal", "ndobc", np.zeros((1, 7)), t_final=1e12)
    with pytest.raises(MemoryEstimateError, match="too many steps"):
        simulate_batch("nominal", "ndobc", np.zeros((1, 7)), t_final=1e300,
                       dt=1e-300)


# -- smaller points ---------------------------------------------------------

def test_seed_error_names_the_option_and_ablation_help_the_horizon():
    res = subprocess.run(CLI + ["sweep", "--samples", "2", "--seed", "-1",
                                "--out", "/nonexistent/x"], env=ENV,
                         capture_output=True, timeout=120)
    assert res.returncode == 2 and b"--seed" in res.stderr
    res = subprocess.run(CLI + ["ablation", "--help"], env=ENV,
                         capture_output=True, timeout=120)
    assert b"120 s" in res.stdout


def test_an_unreadable_config_is_named(tmp_path):
    (tmp_path / "montecarlo.csv.config.json").write_text("{")
    with pytest.raises(ConfigMismatch, match="montecarlo.csv.config.json "
                       "is not a readable configuration"):
        run_montecarlo(tmp_path, 2, t_final=2.0, jobs=1,
                       controllers=("ndobc",), progress=False, resume=True)


def test_final_files_follow_the_umask(finished):
    out, _ = finished
    mask = os.umask(0o022)
    os.umask(mask)
    for name in ("montecarlo.csv", "montecarlo.csv.config.json",
                 "summary.json"):
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~mask, name


def test_plots_only_says_a_sweep_is_partial(tmp_path):
    cmd = CLI + ["sweep", "--samples", "3", "--t-final", "2",
                 "--controllers", "ndobc", "--jobs", "1", "--out",
                 str(tmp_path)]
    subprocess.run(cmd, env=ENV, check=True, capture_output=True,
                   timeout=300)
    csv_path = tmp_path / "sweep.csv"
    csv_path.write_text("".join(csv_path.read_text().splitlines(True)[:-1]))
    res = subprocess.run(CLI + ["sweep", "--plots-only", "--out",
                                str(tmp_path)], env=ENV, capture_output=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr.decode()[-800:]
    assert b"holds 2 of the sweep's 3 runs" in res.stderr


def test_simulate_batch_warns_outside_the_box_once():
    from ahvctl.sim.batch import simulate_batch

    P = np.zeros((3, 7))
    P[1, 2] = P[2, 0] = 0.3
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate_batch("nominal", "ndobc", P, t_final=0.1)
    box = [str(w.message) for w in caught if "outside" in str(w.message)]
    assert box == ["2 of the 3 perturbations lie outside the paper's box "
                   "|Delta| <= 0.25 (the first: row 1, D_S = 0.3)"]


def test_a_bad_jobs_is_refused_by_the_studies(tmp_path):
    for bad, error in ((0, InputError), ("2", InputTypeError)):
        with pytest.raises(error, match="jobs must be"):
            run_montecarlo(tmp_path / "mc", 2, t_final=2.0, jobs=bad,
                           controllers=("ndobc",), progress=False)
        assert not (tmp_path / "mc").exists()


# -- stopping a study that runs on a Dask cluster -------------------------

class Cluster(str):
    """A Dask cluster's address; ``nannies``: its workers' nanny
    processes (each runs its worker as a child and restarts it)."""
    nannies: list


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A scheduler and two one-thread workers on loopback, as processes.
    The scheduler fails a task once two of its workers died running it
    (allowed-failures 1: as the local pool does)."""
    import socket

    pytest.importorskip("distributed")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = Cluster(f"tcp://127.0.0.1:{port}")
    here = tmp_path_factory.mktemp("dask")
    procs = [subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
         "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"],
        env=dict(ENV, DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES="1"),
        cwd=here, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, start_new_session=True)]
    for _ in range(2):
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address,
             "--nthreads", "1", "--nworkers", "1", "--no-dashboard"],
            env=ENV, cwd=here, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True))
    address.nannies = [p.pid for p in procs[1:]]
    try:
        wait_for_workers(address)
        yield address
    finally:
        for p in procs:
            if group_left(p.pid):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def wait_for_workers(address, n=2, timeout=120):
    from distributed import Client
    with Client(address, timeout=60) as client:
        client.wait_for_workers(n, timeout=timeout)


def scheduler_tasks(address) -> int:
    """How many tasks the scheduler holds (0: idle, nothing queued)."""
    from distributed import Client
    with Client(address, timeout=60) as client:
        return client.run_on_scheduler(
            lambda dask_scheduler: len(dask_scheduler.tasks))


@pytest.mark.slow
@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130),
                                            (signal.SIGTERM, 143)])
def test_stopping_a_dask_study(dask_cluster, tmp_path, signum, status):
    """SIGINT / SIGTERM of a montecarlo on a Dask cluster: exit 130 / 143
    within seconds, every finished row whole; --resume completes it."""
    cmd = CLI + ["montecarlo", "--samples", "500", "--t-final", "100",
                 "--seed", "2", "--controllers", "ndobc,baseline",
                 "--scheduler", dask_cluster, "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    wait_for_lines(tmp_path / "montecarlo.csv", 30, proc)
    t0 = time.time()
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err.decode()[-800:]
    assert time.time() - t0 < 10
    assert "--resume" in err.decode().strip().splitlines()[-1]
    rows = rows_of(tmp_path / "montecarlo.csv")
    assert 0 < len(rows) < 1000
    res = subprocess.run(cmd + ["--resume"], env=ENV, capture_output=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr.decode()[-800:]
    assert "TornRowWarning" not in res.stderr.decode()
    rows = rows_of(tmp_path / "montecarlo.csv")
    assert len({(r["sample"], r["controller"]) for r in rows}) == 1000


DASK_SWEEP = CLI + ["sweep", "--samples", "300", "--seed", "3", "--t-final",
                    "100", "--controllers", "ndobc,baseline"]


@pytest.fixture(scope="module")
def sweep_reference(tmp_path_factory):
    """The sweep of the Dask tests, run uninterrupted on local workers."""
    out = tmp_path_factory.mktemp("sweep_ref")
    subprocess.run(DASK_SWEEP + ["--jobs", "2", "--out", str(out)], env=ENV,
                   check=True, capture_output=True, timeout=900)
    return out


def same_sweep(out, reference):
    """sweep.csv and every error trace byte-identical to the reference's."""
    assert (out / "sweep.csv").read_bytes() == \
        (reference / "sweep.csv").read_bytes()
    names = sorted(p.name for p in (reference / "traces").iterdir())
    assert sorted(p.name for p in (out / "traces").iterdir()) == names
    for name in names:
        assert (out / "traces" / name).read_bytes() == \
            (reference / "traces" / name).read_bytes(), name


@pytest.mark.slow
@pytest.mark.parametrize("signum, status", [(signal.SIGINT, 130),
                                            (signal.SIGTERM, 143)])
def test_stopping_a_dask_sweep(dask_cluster, sweep_reference, tmp_path,
                               signum, status):
    """SIGINT / SIGTERM of a sweep on a Dask cluster: exit 130 / 143 within
    seconds saying how many runs finished, exactly those rows on disk
    (each ok run with its trace), the cluster's futures cancelled;
    --resume completes it byte-identical to an uninterrupted sweep."""
    import re

    cmd = DASK_SWEEP + ["--scheduler", dask_cluster, "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    wait_for_lines(tmp_path / "sweep.csv", 30, proc)
    t0 = time.time()
    os.killpg(proc.pid, signum)
    _, err = proc.communicate(timeout=60)
    err = err.decode()
    assert proc.returncode == status, err[-800:]
    assert time.time() - t0 < 10
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "--resume" in last
    from ahvctl.studies.sweep import BATCH_BLOCK

    # 300 samples x 2 controllers in tasks of BATCH_BLOCK samples
    tasks = 2 * -(-300 // BATCH_BLOCK)
    done = int(re.search(rf"after (\d+) of {tasks} tasks", last).group(1))
    rows = rows_of(tmp_path / "sweep.csv")
    assert 30 <= len(rows) == BATCH_BLOCK * done < 600
    traces = {p.name for p in (tmp_path / "traces").iterdir()}
    assert traces == {f"{r['sample']}_{r['controller']}.npy" for r in rows
                      if r["outcome"] == "ok"}
    deadline = time.time() + 10      # cancelled: the scheduler empties
    while scheduler_tasks(dask_cluster) and time.time() < deadline:
        time.sleep(0.2)
    assert scheduler_tasks(dask_cluster) == 0
    res = subprocess.run(cmd + ["--resume"], env=ENV, capture_output=True,
                         timeout=900)
    assert res.returncode == 0, res.stderr.decode()[-800:]
    assert "TornRowWarning" not in res.stderr.decode()
    same_sweep(tmp_path, sweep_reference)


@pytest.mark.slow
def test_a_killed_dask_worker_costs_no_row(dask_cluster, sweep_reference,
                                           tmp_path):
    """kill -9 of one Dask worker process mid-sweep: its nanny starts
    another, the scheduler reruns its runs; the sweep completes with every
    row (none worker_lost), byte-identical to an uninterrupted one."""
    cmd = DASK_SWEEP + ["--scheduler", dask_cluster, "--out", str(tmp_path)]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        wait_for_lines(tmp_path / "sweep.csv", 30, proc)
        nanny = dask_cluster.nannies[0]
        worker = subprocess.run(["pgrep", "-P", str(nanny), "-f",
                                 "spawn_main"], capture_output=True,
                                check=True).stdout.split()
        assert len(worker) == 1
        os.kill(int(worker[0]), signal.SIGKILL)
        _, err = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err.decode()[-800:]
    rows = rows_of(tmp_path / "sweep.csv")
    assert len(rows) == 600
    assert "worker_lost" not in {r["outcome"] for r in rows}
    same_sweep(tmp_path, sweep_reference)
    wait_for_workers(dask_cluster, 2, timeout=60)   # restarted by the nanny


LOSES_A_WORKER = """
import os, sys, time
from ahvctl.tools.runner import run_tasks

marks = sys.argv[2]

def work(k):
    if k == 1:
        # the other tasks finish first, whichever worker holds them (a
        # task queued behind this one is stolen by the idle worker), and
        # their results reach the client before this worker dies
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60 and not all(
                os.path.exists(os.path.join(marks, str(j))) for j in (0, 2)):
            time.sleep(0.05)
        time.sleep(2)
        os._exit(1)             # this task kills its worker, every time
    open(os.path.join(marks, str(k)), "w").close()
    return 10 * k

got = {}
run_tasks(work, range(3), got.__setitem__, scheduler=sys.argv[1],
          on_lost=lambda k: "lost")
print(sorted(got.items()), flush=True)
try:
    run_tasks(work, [1], got.__setitem__, scheduler=sys.argv[1])
except RuntimeError as exc:
    print(exc)
"""


@pytest.mark.slow
def test_a_task_that_kills_its_dask_workers_is_lost(dask_cluster, tmp_path):
    """A task whose worker dies each time it runs: lost (on_lost) once the
    scheduler gives up on it, here after two deaths; the other tasks'
    results arrive; without on_lost a one-line RuntimeError."""
    res = subprocess.run([sys.executable, "-c", LOSES_A_WORKER,
                          dask_cluster, str(tmp_path)], env=ENV,
                         capture_output=True, timeout=300)
    assert res.returncode == 0, res.stderr.decode()[-800:]
    assert res.stdout.decode().splitlines() == [
        "[(0, 0), (1, 'lost'), (2, 20)]",
        f"task 0 lost its worker 2 times (on {dask_cluster})"]
    wait_for_workers(dask_cluster, 2, timeout=60)
