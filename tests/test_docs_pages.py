"""The reference pages of the site agree with the code.

docs/conventions.md names the signals of each table in the order of
ahvctl.constants (the build fills in units and order from there and stops on
a mismatch; this checks the same without Sphinx); docs/glossary.md defines
the terms the other pages use.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ahvctl import constants as c
from ahvctl.sim.prepare import HEAD_OUTPUTS

DOCS = Path(__file__).resolve().parent.parent / "docs"

#: The constant each ``ahvctl-signals`` table of conventions.md follows.
TABLES = {
    "states": c.STATE_NAMES,
    "inputs": c.INPUT_NAMES,
    "commands": c.COMMAND_NAMES,
    "disturbances": c.DISTURBANCE_NAMES,
    "perturbations": c.PERTURBATION_NAMES,
    "observer": c.XBAR_NAMES,
    "outputs": HEAD_OUTPUTS,
}
SIGNALS = re.compile(r"^```\{ahvctl-signals\} (\w+)\n(.*?)^```", re.M | re.S)


def _tables() -> dict[str, list[str]]:
    text = (DOCS / "conventions.md").read_text()
    return {m.group(1): [ln.partition(":")[0].strip()
                         for ln in m.group(2).splitlines() if ln.strip()]
            for m in SIGNALS.finditer(text)}


def test_conventions_tables_follow_the_constants():
    tables = _tables()
    assert set(tables) == set(TABLES)
    for kind, names in tables.items():
        assert names == list(TABLES[kind]), kind


def test_conventions_units_are_the_constants():
    """The directive's generated columns (when Sphinx is installed)."""
    pytest.importorskip("sphinx")
    import sys
    sys.path.insert(0, str(DOCS / "_ext"))
    try:
        import ahvdocs
    finally:
        sys.path.remove(str(DOCS / "_ext"))
    _, states = ahvdocs.signal_rows("states")
    assert [(r[1], r[2]) for r in states] == list(c.STATE_UNITS.items())
    _, inputs = ahvdocs.signal_rows("inputs")
    assert [(r[1], r[2]) for r in inputs] == list(c.INPUT_UNITS.items())
    _, dist = ahvdocs.signal_rows("disturbances")
    assert [r[2] for r in dist] == ["ft/s²", "rad/s", "ft/s", "rad/s",
                                    "rad/s²", "1/s²"]
    for kind, names in TABLES.items():
        _, rows = ahvdocs.signal_rows(kind)
        assert [r[1] for r in rows] == list(names), kind


#: Terms the glossary must define (the ones the pages and lessons use).
TERMS = ["NDO", "NDOBC", "NDI", "IRD", "DRD", "LDO", "disk margin",
         "gain margin", "phase margin", "delay margin", "lumped disturbance",
         "matched disturbance", "mismatched disturbance", "relative degree",
         "trim", "ZOH", "RK4 switch", "end error", "Remark 3"]


def test_glossary_defines_the_terms():
    text = (DOCS / "glossary.md").read_text()
    body = re.search(r"```\{glossary\}\n(.*?)^```", text, re.M | re.S)
    assert body
    defined = set()
    for ln in body.group(1).splitlines():
        if ln and not ln.startswith(" "):
            defined.update(t.strip() for t in ln.split(","))
    missing = [t for t in TERMS if t not in defined]
    assert not missing, missing
    # alphabetical, as the page says
    heads = [ln for ln in body.group(1).splitlines()
             if ln and not ln.startswith(" ")]
    assert heads == sorted(heads, key=str.lower)


def _screenshots():
    import importlib.util
    spec = importlib.util.spec_from_file_location(
        "screenshots", DOCS / "screenshots.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_screenshots_without_a_browser_stop_with_one_line(
        tmp_path, monkeypatch, capsys):
    """docs/screenshots.py (not run by the tests: it needs a browser and a
    built site) says in one line that it has no browser, exit status 2."""
    mod = _screenshots()
    (tmp_path / "index.html").write_text("<html></html>")
    monkeypatch.delenv("AHVCTL_CHROMIUM", raising=False)
    monkeypatch.setattr(mod.shutil, "which", lambda name: None)
    monkeypatch.setattr(mod, "_playwright_chromium", lambda: False)
    assert mod.main(["--site", str(tmp_path), "--out", str(tmp_path / "s"),
                     "index"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "no headless browser found" in err
    assert not (tmp_path / "s").exists()


def test_screenshots_without_a_site_stop_with_one_line(tmp_path, capsys):
    mod = _screenshots()
    assert mod.main(["--site", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "build it first" in err
