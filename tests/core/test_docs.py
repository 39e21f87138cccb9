"""Every reference in the repository resolves inside the repository.

A user's clone has only the repository: no development-only folders beside it
(the "shared" background of the developers), no specification file outside
docs/. So: no file may point outside the repository, every Markdown link
(file and #anchor) resolves, every `docs/<name>.md` named anywhere exists,
and every repository path written in backticks in a Markdown file exists
(from the repository root, or from the file's folder for a package README).
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: generated or third-party trees (not in a clone, or not ours)
SKIP_DIRS = {".git", ".venv", "build", "install", "log", "node_modules", "__pycache__", ".pytest_cache", "out"}
TEXT_SUFFIXES = {".md", ".py", ".sh", ".yaml", ".yml", ".txt", ".cfg", ".toml", ".xml", ".msg", ".meta", ".js",
                 ".json", ".ini", ""}
#: references to development-only material that users' clones do not have (built from
#: pieces so that this file does not match itself)
OUTSIDE = [re.compile(p) for p in (re.escape("../" + "shared"), r"\b" + "SPEC" + r"\.md\b",
                                   r"\bROS_" + r"ENV\b", r"\bSTY" + r"LE\.md\b", r"\bSPEC" + r"\s+(section\s+)?\d",
                                   r"\bseeds" + r"/")]


def _files(suffixes=TEXT_SUFFIXES):
    for p in ROOT.rglob("*"):
        rel = p.relative_to(ROOT)
        if any(part in SKIP_DIRS for part in rel.parts[:-1]) or not p.is_file():
            continue
        if rel.parts[0] == "bags" and p.name != "README.md":      # recorded runs, not committed
            continue
        if p.suffix in suffixes and p.stat().st_size < 2_000_000:
            yield p


def _text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return ""


def test_no_reference_points_outside_the_repository():
    bad = []
    for p in _files():
        for n, line in enumerate(_text(p).splitlines(), 1):
            if any(rx.search(line) for rx in OUTSIDE):
                bad.append(f"{p.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not bad, "references to material outside the repository:\n" + "\n".join(bad)


def slug(heading: str) -> str:
    """GitHub's anchor for a Markdown heading."""
    s = heading.strip().lower()
    s = re.sub(r"[^\w\- ]", "", s)
    return s.replace(" ", "-")


def _anchors(md: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    in_code = False
    for line in _text(md).splitlines():
        if line.startswith("```"):
            in_code = not in_code
        m = re.match(r"^(#{1,6})\s+(.*)$", line)
        if m and not in_code:
            s = slug(m.group(2))
            k = seen.get(s, 0)
            out.add(s if k == 0 else f"{s}-{k}")
            seen[s] = k + 1
    return out


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def test_markdown_links_resolve():
    bad = []
    for md in _files({".md"}):
        for target in LINK.findall(_text(md)):
            if re.match(r"^[a-z]+:", target):        # http:, https:, mailto:
                continue
            path, _, anchor = target.partition("#")
            dest = (md.parent / path).resolve() if path else md
            where = f"{md.relative_to(ROOT)}: ({target})"
            if not dest.exists():
                bad.append(f"{where}: no such file")
            elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
                bad.append(f"{where}: no heading with anchor #{anchor}")
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_named_docs_files_exist():
    bad = []
    for p in _files():
        for name in set(re.findall(r"\bdocs/([\w.-]+\.md)\b", _text(p))):
            if not (ROOT / "docs" / name).is_file():
                bad.append(f"{p.relative_to(ROOT)}: docs/{name}")
    assert not bad, "files name docs/ pages that do not exist:\n" + "\n".join(bad)


#: repository paths in backticks: `src/torsion/model.py`, `tests/core/`, ...
PATH = re.compile(r"`((?:src|tests|scripts|docs|torsion_msgs|torsion_plant|torsion_control|torsion_rig_driver)"
                  r"/[^`\s]*)`")


@pytest.mark.parametrize("md", sorted(str(p.relative_to(ROOT)) for p in _files({".md"})))
def test_paths_in_docs_exist(md):
    missing = []
    for raw in PATH.findall(_text(ROOT / md)):
        path = raw.rstrip(".,:;)")
        if any(c in path for c in "<>*{}$") or "node_modules" in path:
            continue                                   # patterns and generated trees
        if re.fullmatch(r"torsion_msgs/(msg/)?[A-Z]\w*", path):
            continue                                   # a message type, not a file
        if not (ROOT / path).exists() and not (ROOT / md).parent.joinpath(path).exists():
            missing.append(path)
    assert not missing, f"{md} names paths that do not exist: {missing}"


def test_docs_index_lists_every_document():
    index = _text(ROOT / "docs" / "README.md")
    listed = set(re.findall(r"\]\(([\w.-]+\.md)\)", index))
    present = {p.name for p in (ROOT / "docs").glob("*.md")} - {"README.md"}
    assert present <= listed, f"docs/README.md does not list {sorted(present - listed)}"
