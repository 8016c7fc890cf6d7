"""README.md and docs/*.md point only at what exists: every relative markdown link (with
its #anchor, where it names a heading of a markdown file) and every repository path they
name under ``mjxreward/``, ``tests/``, ``results/``, ``notebooks/``, ``scenes/`` and
``train/experiments/``; and docs/architecture.md's module table names every module of the
package. Plain text, no import of the package: a moved file or a renamed heading fails
here, not in a newcomer's browser."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.M | re.S)
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
#: A repository path as prose or a command names it: the prefix, then path characters.
#: Not preceded by a path character, so ``/work/runs/...`` or ``OUT/results/...`` do not count.
PATH = re.compile(r"(?<![\w./~-])((?:mjxreward|tests|results|notebooks|scenes|train/experiments)/[\w./{},*<>-]*)")
#: A placeholder segment (`results/NAME`, `results/tableN`, `OUT/heldout/<cell>`) or a glob
#: stands for many paths, not one.
PLACEHOLDER = re.compile(r"^(?:[A-Z]{2,}\w*|[a-z_]+[NM]|.*[<>{}*].*)$")


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens.

    >>> slug("Corrections (2026-12-16)")
    'corrections-2026-12-16'
    >>> slug("`make train`, measured")
    'make-train-measured'
    """
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """The anchors of a markdown page's headings (a repeated one gains -1, -2 ...)."""
    seen: dict[str, int] = {}
    out = set()
    for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", FENCE.sub("", text), re.M):
        s = slug(m.group(1))
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")
        seen[s] = n + 1
    return out


def broken_links(page: Path, text: str, root: Path = ROOT) -> list[str]:
    """The relative links of ``text`` (the content of ``page``) whose file or heading is missing."""
    bad = []
    for m in LINK.finditer(FENCE.sub("", text)):
        target = m.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto: ...
            continue
        path, _, anchor = target.partition("#")
        if not path:
            if anchor not in anchors(text):
                bad.append(f"{target} (no heading #{anchor} on this page)")
            continue
        dest = (page.parent / path).resolve()
        if not dest.exists() or root not in (dest, *dest.parents):
            bad.append(f"{target} (no such file)")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text()):
            bad.append(f"{target} (no heading #{anchor} in {dest.relative_to(root)})")
    return bad


def missing_paths(text: str, root: Path = ROOT) -> list[str]:
    """The repository paths (:data:`PATH`) named in ``text`` that do not exist."""
    bad = []
    for m in PATH.finditer(text):
        path = m.group(1).rstrip(".,;:")
        if any(PLACEHOLDER.match(part) for part in path.split("/") if part):
            continue
        if not (root / path).exists():
            bad.append(path)
    return sorted(set(bad))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page):
    assert broken_links(page, page.read_text()) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_named_repository_path_exists(page):
    assert missing_paths(page.read_text()) == []


def test_the_checks_catch_a_broken_link_a_missing_heading_and_a_missing_module():
    page = ROOT / "docs" / "example.md"  # where the text would stand; it need not exist
    text = """# A page

[fine](results.md#corrections-2026-12-16) [fine too](../README.md) [web](https://x.org)
[moved](training.md#no-such-heading) [gone](nowhere.md) ![lost](../results/table5/no.png)
[here](#a-page) [not here](#another-page)
`mjxreward/runner/program.py` and `mjxreward/rewards/` exist; `mjxreward/runner/gone.py`,
tests/test_gone.py and results/table9/report.md do not. results/NAME is a placeholder.

```bash
[not a link](missing.md)
```
"""
    assert broken_links(page, text) == [
        "training.md#no-such-heading (no heading #no-such-heading in docs/training.md)",
        "nowhere.md (no such file)",
        "../results/table5/no.png (no such file)",
        "#another-page (no heading #another-page on this page)",
    ]
    assert missing_paths(text) == [
        "mjxreward/runner/gone.py", "results/table9/report.md", "tests/test_gone.py"]


def module_table(text: str) -> dict[str, set[str]]:
    """docs/architecture.md's table: each row's folders (first column, ``mjxreward/...``)
    and the ``*.py`` files its second column names."""
    rows = {}
    for line in text.splitlines():
        cells = line.split("|")
        if len(cells) < 4 or not cells[1].strip().startswith("`mjxreward/"):
            continue
        where = re.findall(r"`(mjxreward/[\w/.]*)`", cells[1])
        # A bare name is a module of the row's folders; a path (`tests/...`, `runner/x.py`) is not.
        rows[" ".join(where)] = set(re.findall(r"(?<![\w/])([a-z_][a-z0-9_]*\.py)\b", cells[2]))
    return rows


def table_problems(text: str, root: Path = ROOT) -> list[str]:
    """Modules of ``root/mjxreward`` the table leaves out, and files it names that do not exist."""
    named, bad = set(), []
    for where, files in module_table(text).items():
        folders = [w for w in where.split() if w.endswith("/")]
        named.update(w for w in where.split() if w.endswith(".py"))
        for f in sorted(files):
            hits = [d + f for d in folders if (root / d / f).exists()]
            named.update(hits)
            if not hits:
                bad.append(f"{f} is not in {' or '.join(folders) or where}")
    for f in sorted((root / "mjxreward").rglob("*.py")):
        rel = f.relative_to(root).as_posix()
        if f.name not in ("__init__.py", "__main__.py") and "__pycache__" not in rel and rel not in named:
            bad.append(f"{rel} is not in the table")
    return bad


def test_the_module_table_names_every_module_and_only_modules_that_exist():
    assert table_problems((ROOT / "docs" / "architecture.md").read_text()) == []


def test_the_module_table_check_catches_a_missing_and_a_stale_row():
    text = """| module | what |
| --- | --- |
| `mjxreward/planners/` | `kinematics.py` (IK), `ompl_adapter.py` (OMPL), `gone.py` (removed) |
"""
    problems = table_problems(text)
    assert "gone.py is not in mjxreward/planners/" in problems
    assert "mjxreward/planners/hybrid.py is not in the table" in problems
    assert "mjxreward/cli/options.py is not in the table" in problems
