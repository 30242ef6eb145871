"""The project speaks of itself: no tracked file dates the work (history lives in the git log)."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# numbered work periods, ticket numbers, the people who did the work
DATING = re.compile(r"\bsessions? [0-9]|\bissues? ?#?[0-9]+|\(issue\b|\bthe lead(?:'s)?\b|\bturn [0-9]", re.I)
BINARY = {".parquet", ".png", ".pdf", ".npz", ".pt"}


def dating_lines(paths: list[Path]) -> list[str]:
    """`file:line: text` for every line of a text file that dates the work."""
    hits = []
    for path in paths:
        if path.suffix in BINARY or path.name.upper().startswith("CHANGELOG") or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        hits += [f"{path.relative_to(ROOT)}:{i}: {line.strip()[:120]}"
                 for i, line in enumerate(text.splitlines(), 1) if DATING.search(line)]
    return hits


def test_the_pattern_catches_dating_words():
    f = ROOT / "tests" / ".wording_probe.md"  # under ROOT, so relative_to works
    try:
        f.write_text("measured in session 7\nthe gate (issue 13)\nissue #4 says\nas in the lead's run\n"
                     "a pytest fixture of scope session\nthe pipeline's stage 3\nturn right\n")
        assert [h.split(":")[1] for h in dating_lines([f])] == ["1", "2", "3", "4"]
    finally:
        f.unlink()


def test_no_tracked_file_dates_the_work():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    hits = dating_lines([ROOT / f for f in files if f != "tests/test_wording.py"])
    assert not hits, "lines that date the work instead of describing it:\n" + "\n".join(hits[:20])
