"""The docs' measured tables are generated blocks, each written by the script that measures it.

A generated block (benchmarks/docs_blocks.py) names its script and block; the script must
exist, offer ``--write-docs`` and write that block into that page. The numbers themselves
are measurements, checked by running the scripts, not by the tests.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from docs_blocks import blocks, write_block  # noqa: E402

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
GENERATED = [(page, *block) for page in PAGES for block in blocks(page)]


def test_the_measured_tables_are_generated_blocks():
    scripts = {script for _, script, _, _ in GENERATED}
    assert {"benchmarks/bench_learning.py"} <= scripts


@pytest.mark.parametrize(
    ("page", "script", "block", "text"), GENERATED, ids=[f"{p.name}:{b}" for p, _, b, _ in GENERATED]
)
def test_each_block_names_a_script_that_writes_it(page, script, block, text):
    source = (ROOT / script).read_text()
    assert "--write-docs" in source, f"{script} has no --write-docs"
    assert f'"{block}"' in source and page.relative_to(ROOT).as_posix() in source, (
        f"{script} does not write block {block!r} into {page.relative_to(ROOT)}"
    )
    assert text.strip(), f"block {block} of {page.name} is empty"


def test_write_block_replaces_only_the_block(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("before\n<!-- generated: benchmarks/x.py table -->\n| old |\n<!-- end generated -->\nafter\n")
    assert write_block(page, "benchmarks/x.py", "table", "| new |\n|---|") is True
    assert page.read_text() == "before\n<!-- generated: benchmarks/x.py table -->\n| new |\n|---|\n<!-- end generated -->\nafter\n"
    assert write_block(page, "benchmarks/x.py", "table", "| new |\n|---|") is False
    with pytest.raises(KeyError, match="has no block"):
        write_block(page, "benchmarks/x.py", "other", "| x |")
