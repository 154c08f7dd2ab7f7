"""Links between the docs land on a heading that exists (GitHub's anchors: the heading lower-cased, its
punctuation dropped, spaces as hyphens), so a renamed record cannot silently orphan its references."""

import re

from conftest import ROOT

LINK = re.compile(r"\]\(([\w\-./]*\.md)?#([\w\-]+)\)")
HEADING = re.compile(r"^#+ (.+)$", re.M)


def anchor(heading: str) -> str:
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_to_a_heading_finds_it():
    files = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    anchors = {f.name: {anchor(h) for h in HEADING.findall(f.read_text(encoding="utf-8"))} for f in files}
    broken = []
    for f in files:
        for target, name in LINK.findall(f.read_text(encoding="utf-8")):
            target = target.rsplit("/", 1)[-1] if target else f.name
            if target in anchors and name not in anchors[target]:
                broken.append(f"{f.name} -> {target}#{name}")
    assert not broken, broken
