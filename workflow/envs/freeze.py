"""Print the exact versions of dualmp's dependency closure, as installed here.

    python workflow/envs/freeze.py > workflow/envs/constraints.txt

Run it in the environment the test suite passed in; the output is a pip
constraints file (`pip install -e ".[test]" -c workflow/envs/constraints.txt`).
"""
from __future__ import annotations

import re
import sys
from importlib import metadata

ROOT = "dualmp"
EXTRAS = {"test"}


def _name(req: str) -> tuple[str, set[str], str]:
    """(normalised name, extras asked for, environment marker) of a requirement string."""
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(\[[^\]]*\])?([^;]*)(;.*)?$", req)
    name = re.sub(r"[-_.]+", "-", m.group(1)).lower()
    extras = {e.strip() for e in (m.group(2) or "[]")[1:-1].split(",") if e.strip()}
    return name, extras, (m.group(4) or "")[1:].strip()


def _applies(marker: str, extras: set[str]) -> bool:
    if not marker:
        return True
    from packaging.markers import Marker

    return any(Marker(marker).evaluate({"extra": e}) for e in (extras or {""}))


def closure() -> dict[str, str]:
    seen: dict[str, str] = {}
    todo = [(ROOT, EXTRAS)]
    while todo:
        name, extras = todo.pop()
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue  # a marker-excluded or optional dependency that is not installed
        key = re.sub(r"[-_.]+", "-", dist.metadata["Name"]).lower()
        if key in seen and not extras:
            continue
        seen[key] = dist.version
        for req in dist.requires or []:
            dep, dep_extras, marker = _name(req)
            if _applies(marker, extras):
                todo.append((dep, dep_extras))
    seen.pop(ROOT, None)
    return dict(sorted(seen.items()))


if __name__ == "__main__":
    print(f"# dualmp's dependency closure as tested (Python {sys.version.split()[0]}); "
          "regenerate: python workflow/envs/freeze.py")
    for name, version in closure().items():
        print(f"{name}=={version}")
