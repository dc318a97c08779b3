"""Shared fixtures: the nominal trim, the generated model functions, a
check that no process of a study is left; the scheduling of the tests
over pytest-xdist's workers."""

from __future__ import annotations

import matplotlib
import pytest

matplotlib.use("Agg")   # examples and plots run headless


@pytest.fixture(scope="session")
def nominal_trim():
    from ahvctl.blocks.trim import trim
    return trim()


@pytest.fixture(scope="session")
def cm():
    from ahvctl.model.codegen import compiled
    return compiled()


def _group_gone(pgid: int, grace: float = 10.0) -> bool:
    """Whether no process of the process group ``pgid`` is left, waiting
    up to ``grace`` s: a study kills its workers with SIGKILL and joins
    them before it exits, but the kernel may still be tearing a killed
    process down on a loaded machine (a worker that went on computing
    would still be there)."""
    import subprocess
    import time

    deadline = time.monotonic() + grace
    while True:
        out = subprocess.run(["pgrep", "-g", str(pgid)], capture_output=True)
        if out.stdout.strip() == b"":
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)


@pytest.fixture
def group_gone():
    """``group_gone(pgid, grace=10.0)``: True once no process of the
    process group is left (stop tests: no worker outlives its study)."""
    return _group_gone


def _shares_module_fixture(item) -> bool:
    info = getattr(item, "_fixtureinfo", None)
    defs = getattr(info, "name2fixturedefs", {}) or {}
    return any(d and d[-1].scope in ("module", "class", "package")
               for d in defs.values())


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Under xdist (``-n``, ``--dist loadgroup``): the tests of a module
    that share a module-scoped fixture (a set of runs, the margins table)
    form one group, run by one worker, so the fixture is computed once;
    and the work units holding a ``slow`` test are handed out first, so
    that no long test starts last while the other worker idles.  A serial
    run keeps the file order."""
    if not hasattr(config, "workerinput"):      # not an xdist worker
        return
    unit = {}
    for item in items:
        if _shares_module_fixture(item):
            name = f"shared:{item.module.__name__}"
            item.add_marker(pytest.mark.xdist_group(name))
            unit[item.nodeid] = name
        else:
            unit[item.nodeid] = item.nodeid
    slow = {unit[i.nodeid] for i in items if i.get_closest_marker("slow")}
    first = {}
    for k, item in enumerate(items):
        first.setdefault(unit[item.nodeid], k)
    order = {item.nodeid: (unit[item.nodeid] not in slow,
                           first[unit[item.nodeid]], k)
             for k, item in enumerate(items)}
    items.sort(key=lambda i: order[i.nodeid])
