"""The project's own docs: every ``docs/NAME.md`` that the code, tests, studies or README cite
exists in the repository, and nothing cites the development notes kept outside it."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [p for d in ("optsample", "tests", "studies", "examples") if (ROOT / d).is_dir()
           for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".yaml", ".md", ".c")]
SOURCES.append(ROOT / "README.md")


def test_cited_docs_exist():
    """Oracle: property of the tree: each cited docs/*.md is a file under docs/."""
    missing = {}
    for path in SOURCES:
        if path.name == "test_docs.py":
            continue
        for name in re.findall(r"docs/([A-Za-z0-9_-]+\.md)", path.read_text(encoding="utf-8")):
            if not (ROOT / "docs" / name).is_file():
                missing.setdefault(name, path.relative_to(ROOT).as_posix())
    assert not missing, f"cited but missing: {missing}"


def test_no_citation_of_notes_outside_the_repository():
    """Oracle: property of the tree: no source names the development notes that live outside the
    repository (their content is in docs/)."""
    pattern = re.compile(r"(?<!docs/)\b(DESIGN|THESIS_NOTES|FIELD_NOTES|API)\.md\b")
    offenders = [p.relative_to(ROOT).as_posix() for p in SOURCES
                 if p.name != "test_docs.py" and pattern.search(p.read_text(encoding="utf-8"))]
    assert not offenders, offenders
