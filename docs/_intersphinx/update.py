"""Download the intersphinx inventories of docs/conf.py into this folder.

The documentation build reads the inventories of the projects it links to
(``INTERSPHINX`` in docs/conf.py) from the files here, ``<name>.inv``,
because the build machines have no network.  Run this script where the
network is reachable to add the missing ones or to refresh them:

    python docs/_intersphinx/update.py            # every project
    python docs/_intersphinx/update.py numpy      # some of them

then commit the files.  The base URL of a project in docs/conf.py should
name the same version as its inventory (a refreshed ``stable`` inventory
goes with a ``stable`` URL).
"""

from __future__ import annotations

import ast
import sys
import urllib.request
import zlib
from pathlib import Path

HERE = Path(__file__).resolve().parent
CONF = HERE.parent / "conf.py"


def projects() -> dict[str, str]:
    """INTERSPHINX of docs/conf.py (read, not imported: conf.py imports
    ahvctl and Sphinx's settings)."""
    for node in ast.parse(CONF.read_text()).body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1
                and getattr(node.targets[0], "id", None) == "INTERSPHINX"):
            return ast.literal_eval(node.value)
    raise SystemExit(f"{CONF}: no INTERSPHINX table")


def check(data: bytes, name: str) -> None:
    """A Sphinx inventory, version 2: four header lines, zlib data."""
    head = data.split(b"\n", 4)
    if len(head) < 5 or head[0] != b"# Sphinx inventory version 2":
        raise ValueError(f"{name}: not a Sphinx inventory (version 2)")
    zlib.decompress(head[4])


def main(argv: list[str]) -> int:
    table = projects()
    names = argv or list(table)
    unknown = sorted(set(names) - set(table))
    if unknown:
        print(f"unknown project(s) {unknown}; docs/conf.py has "
              f"{sorted(table)}", file=sys.stderr)
        return 2
    failed = 0
    for name in names:
        url = table[name] + "objects.inv"
        try:
            with urllib.request.urlopen(url, timeout=30) as resp:
                data = resp.read()
            check(data, name)
        except (OSError, ValueError, zlib.error) as exc:
            print(f"{name}: {url}: {exc}", file=sys.stderr)
            failed += 1
            continue
        (HERE / f"{name}.inv").write_bytes(data)
        print(f"{name}: {len(data)} bytes from {url}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
