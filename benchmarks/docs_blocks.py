"""The numbers in the docs, written by the scripts that measure them.

A page holds a generated block between two markers that name the script
and the block::

    <!-- generated: benchmarks/bench_learning.py learners -->
    | learner | wall [ms] | ... |
    <!-- end generated -->

A benchmark run with ``--write-docs`` replaces the text between the markers
of each block it measures (:func:`write_block`), so a table cannot drift from
the code that produced it without a diff that shows it. ``tests/test_docs_numbers.py``
checks that every block names a script that exists and writes that block.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

__all__ = ["ROOT", "BEGIN", "END", "blocks", "write_block"]

ROOT = Path(__file__).resolve().parents[1]
#: ``<!-- generated: benchmarks/<script>.py <block> -->``
BEGIN = re.compile(r"<!-- generated: (?P<script>\S+\.py) (?P<block>[\w-]+) -->")
END = "<!-- end generated -->"


def blocks(page: Path) -> Iterator[tuple[str, str, str]]:
    """``(script, block, text)`` of each generated block of ``page``, in order.

    Raises
    ------
    ValueError
        For a begin marker without its end marker.
    """
    text = page.read_text()
    for match in BEGIN.finditer(text):
        end = text.find(END, match.end())
        if end < 0:
            raise ValueError(f"{page}: block {match['block']} of {match['script']} has no '{END}'")
        yield match["script"], match["block"], text[match.end() : end].strip("\n")


def write_block(page: str | Path, script: str, block: str, markdown: str) -> bool:
    """Replace the text of block ``block`` of ``script`` in ``page``; True if it changed.

    Raises
    ------
    KeyError
        If the page has no such block (add its two markers where the table belongs).
    """
    path = Path(page)
    if not path.is_absolute():
        path = ROOT / path
    text = path.read_text()
    begin = f"<!-- generated: {script} {block} -->"
    start = text.find(begin)
    if start < 0:
        raise KeyError(f"{path} has no block '{begin}'")
    start += len(begin)
    end = text.find(END, start)
    if end < 0:
        raise ValueError(f"{path}: block {block} of {script} has no '{END}'")
    updated = text[:start] + "\n" + markdown.strip("\n") + "\n" + text[end:]
    if updated != text:
        path.write_text(updated)
    return updated != text
