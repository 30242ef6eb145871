"""The repository stands alone, and docs/data.md documents every column the code writes.

* No tracked text file points outside the repository (to the shared design
  notes or the paper's text file beside it).
* Every column of every file the workflow writes is a row of the matching
  column table in docs/data.md, and the tables list no column the code does
  not write.
* Relative Markdown links resolve: the file exists and, for a link into a
  Markdown file, so does the heading the anchor names.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA_MD = ROOT / "docs" / "data.md"
# Built from pieces so that this file does not contain them itself.
FORBIDDEN = ("../" + "shared", "DESI" + "GN §")


def tracked_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / p for p in out.decode().split("\0") if p]


def text_of(path: Path) -> str | None:
    """The file's text, or None for a binary (a NUL byte) or missing file."""
    if not path.is_file():
        return None
    data = path.read_bytes()
    if b"\0" in data:
        return None
    return data.decode("utf-8", errors="replace")


def test_no_tracked_file_points_outside_the_repository():
    bad = []
    for path in tracked_files():
        text = text_of(path)
        if text is None:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if any(s in line for s in FORBIDDEN):
                bad.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, "pointers outside the repository:\n" + "\n".join(bad)


# ---------------------------------------------------------------- data.md column tables
def column_tables(text: str) -> dict[str, list[str]]:
    """{heading: the `names` in the first cell of each body row} for every Markdown
    table whose header's first cell is "column"."""
    tables: dict[str, list[str]] = {}
    heading, in_table, is_columns = None, False, False
    for line in text.splitlines():
        m = re.match(r"#{1,6}\s+(.*\S)", line)
        if m:
            heading, in_table = m.group(1), False
            continue
        if not line.startswith("|"):
            in_table = False
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not in_table:  # the header row
            in_table, is_columns = True, cells[0].lower() == "column"
            if is_columns:
                assert heading not in tables, f"two column tables under the heading {heading!r}"
                tables[heading] = []
            continue
        if not is_columns or set(cells[0]) <= set("-: "):
            continue  # another kind of table, or the separator row
        name = re.fullmatch(r"`([^`]+)`", cells[0])
        assert name, f"data.md, table {heading!r}: first cell {cells[0]!r} is not a `column` name"
        tables[heading].append(name.group(1))
    return tables


def training_log_columns(tmp_path: Path) -> tuple[str, ...]:
    from dualmp.learning.train import write_log

    path = tmp_path / "log.csv"
    write_log([], path)
    return tuple(path.read_text().splitlines()[0].split(","))


def written_columns(tmp_path: Path) -> dict[str, tuple[str, ...]]:
    from dualmp.learning.dagger import DAGGER_COLUMNS, SUMMARY_COLUMNS
    from dualmp.learning.demos import DEMO_COLUMNS
    from dualmp.reports.continual import PROBE_COLUMNS
    from dualmp.portfolio_model import PORTFOLIO_COLUMNS
    from dualmp.cross_family import EXTRA_COLUMNS as GEN_COLUMNS
    from dualmp.reports.pareto import PARETO_COLUMNS
    from dualmp.scenario import EXTRA_COLUMNS, INSTANCE_COLUMNS
    from dualmp.solve import RESULT_COLUMNS, TRAJECTORY_COLUMNS

    return {
        "Instance columns": INSTANCE_COLUMNS + EXTRA_COLUMNS,
        "Result columns": RESULT_COLUMNS,
        "Trajectory columns": TRAJECTORY_COLUMNS,
        "Demonstration columns": DEMO_COLUMNS,
        "DAgger relabel columns": DAGGER_COLUMNS,
        "DAgger summary columns": SUMMARY_COLUMNS,
        "Probe columns": PROBE_COLUMNS,
        "Training log columns": training_log_columns(tmp_path),
        "Pareto columns": PARETO_COLUMNS,
        "Portfolio model columns": PORTFOLIO_COLUMNS,
        "Generalisation columns": RESULT_COLUMNS + GEN_COLUMNS,
    }


def test_the_column_table_parser():
    text = "## A\n\n| column | type |\n| --- | --- |\n| `a` | int |\n| `b` | str |\n\n| key | x |\n| --- | --- |\n| k | 1 |\n"
    assert column_tables(text) == {"A": ["a", "b"]}
    with pytest.raises(AssertionError, match="not a `column` name"):
        column_tables("## A\n| column |\n| --- |\n| a |\n")


def test_data_md_documents_every_column(tmp_path):
    tables = column_tables(DATA_MD.read_text())
    problems = []
    for heading, cols in written_columns(tmp_path).items():
        if heading not in tables:
            problems.append(f"no column table under a heading {heading!r}")
            continue
        doc = tables[heading]
        if dupes := sorted({c for c in doc if doc.count(c) > 1}):
            problems.append(f"{heading}: listed twice: {', '.join(dupes)}")
        if missing := [c for c in cols if c not in doc]:
            problems.append(f"{heading}: written but not documented: {', '.join(missing)}")
        if extra := [c for c in doc if c not in cols]:
            problems.append(f"{heading}: documented but not written: {', '.join(extra)}")
    assert not problems, "docs/data.md is out of date:\n" + "\n".join(problems)


def rule_outputs(smk_text: str) -> list[str]:
    """The data/ path patterns of every ``output:`` block of a rule file: quoted paths, and
    the templates of dualmp/paths.py it names (``paths.NAME``, ``paths.fill(paths.NAME, ...)``)."""
    from dualmp import paths as layout

    paths, indent = [], None
    for line in smk_text.splitlines():
        depth = len(line) - len(line.lstrip())
        if line.strip() == "output:":
            indent = depth
            continue
        if indent is not None and line.strip() and depth <= indent:
            indent = None
        if indent is not None:
            # expand("data/x/{{family}}/{planner}..."): {{family}} is the wildcard, {planner} expanded
            paths += [re.sub(r"\{\{(\w+)\}\}", r"{\1}", p) for p in re.findall(r'"(data/[^"]+)"', line)]
            fills = re.findall(r"paths\.fill\([^()]*\)", line)
            paths += [eval(call, {"paths": layout}) for call in fills]  # noqa: S307 (the rule file's own expression)
            rest = re.sub(r"paths\.fill\([^()]*\)", "", line)
            paths += [getattr(layout, name) for name in re.findall(r"paths\.([A-Z_]+)", rest)]
    return paths


def test_data_md_covers_every_workflow_output():
    """Every output path pattern of the rules under data/ is in data.md's file list."""
    doc = DATA_MD.read_text()
    outputs = {smk.name: rule_outputs(smk.read_text()) for smk in sorted((ROOT / "workflow" / "rules").glob("*.smk"))}
    assert sum(map(len, outputs.values())) >= 20, outputs  # the parser found the outputs
    missing = [f"{name}: {p}" for name, paths in outputs.items() for p in paths if f"`{p}`" not in doc]
    assert not missing, "workflow outputs missing from docs/data.md:\n" + "\n".join(missing)


# ---------------------------------------------------------------- links
def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(md: Path) -> set[str]:
    return {github_anchor(m) for m in re.findall(r"^#{1,6}\s+(.*\S)", md.read_text(), flags=re.M)}


def test_github_anchor():
    assert github_anchor("Horizon, timeout and robot") == "horizon-timeout-and-robot"
    assert github_anchor("Objective (`losses.py`)") == "objective-lossespy"
    assert github_anchor("Checkpoints (.pt)") == "checkpoints-pt"


def test_relative_markdown_links_resolve():
    mds = {p for p in tracked_files() if p.suffix == ".md"} | set((ROOT / "docs").glob("*.md"))
    bad = []
    for md in sorted(mds):
        if not md.is_file():
            continue
        for target in re.findall(r"\]\(([^)\s]+)\)", md.read_text()):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto:
            file, _, anchor = target.partition("#")
            dest = (md.parent / file).resolve() if file else md
            if not dest.exists():
                bad.append(f"{md.relative_to(ROOT)}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
                bad.append(f"{md.relative_to(ROOT)}: {target} (no such heading)")
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_readme_links_the_docs():
    readme = (ROOT / "README.md").read_text()
    for page in ("docs/spec.md", "docs/data.md", "docs/deviations.md"):
        assert f"]({page}" in readme, f"README does not link {page}"
