"""Atomic writes of report files: a killed job leaves the old file or the new one, never half of one."""
from __future__ import annotations

import os
from pathlib import Path
import tempfile

import pandas as pd

from .tables import _write


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to a temporary name beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_table(out_dir: str | Path, stem: str, md: str, csv: pd.DataFrame, tex: str) -> list[Path]:
    """``tables._write`` (stem.md, stem.csv, stem.tex) into a temporary directory
    inside ``out_dir``, each file then renamed into place."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    with tempfile.TemporaryDirectory(dir=out_dir, prefix=f".{stem}.") as tmp:
        for p in _write(Path(tmp), stem, md, csv, tex):
            os.replace(p, out_dir / p.name)
            paths.append(out_dir / p.name)
    return paths
