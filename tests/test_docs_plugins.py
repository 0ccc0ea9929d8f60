"""docs/plugins.md says what the code does: the tutorial is the example fixture and runs, the
tables of what each kind implements and of the contract checks match psmkit."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures import FIXTURES, install_distribution

from psmkit.registry import KINDS
from psmkit.testing import CONTRACTS, PARTNERS

PAGE = Path(__file__).parents[1] / "docs" / "plugins.md"
TEXT = PAGE.read_text()

#: Attributes a plugin must set that are not abstract methods, by kind.
REQUIRED_ATTRIBUTES = {"model": {"joint_names"}}
#: Public members of a base class that are helpers a plugin calls, not capabilities it declares.
HELPERS = {"objective": {"missing_signals"}, "dataset": set()}


def section(title: str) -> str:
    start = TEXT.index(f"## {title}\n")
    end = TEXT.find("\n## ", start + 1)
    return TEXT[start : end if end >= 0 else None]


def file_blocks() -> dict[str, str]:
    """Code blocks introduced by a line that ends with a backticked file name and a colon."""
    return {
        name: body
        for name, body in re.findall(r"`([\w.-]+\.\w+)`[^\n`]*:\n\n```\w*\n(.*?)```", TEXT, flags=re.S)
    }


def table(text: str) -> list[list[str]]:
    """The body rows of the first Markdown table in ``text`` (a ``|`` inside backticks is no border)."""
    lines = [line for line in text.splitlines() if line.startswith("|")]
    rows = []
    for line in lines[2:]:
        cells, cell, code = [], "", False
        for char in line.strip()[1:-1]:
            if char == "`":
                code = not code
            if char == "|" and not code:
                cells.append(cell.strip())
                cell = ""
            else:
                cell += char
        rows.append([*cells, cell.strip()])
    return rows


def names(cell: str) -> set[str]:
    """The identifiers a cell names in backticks (``fit(space, demos)`` -> ``fit``)."""
    return {re.match(r"[A-Za-z_]\w*", code).group(0) for code in re.findall(r"`([^`]+)`", cell) if re.match(r"[A-Za-z_]", code)}


def capabilities(base: type, kind: str) -> set[str]:
    abstract = set(base.__abstractmethods__)
    own = {name for name in vars(base) if not name.startswith("_")}
    return own - abstract - HELPERS.get(kind, set()) - REQUIRED_ATTRIBUTES.get(kind, set())


def test_the_tutorial_shows_the_example_project_as_it_is():
    blocks = file_blocks()
    for name in ("psmkit_example_objective.py", "pyproject.toml", "test_gentle_arrival.py"):
        assert blocks[name] == (FIXTURES / "psmkit_example" / name).read_text(), f"docs/plugins.md shows another {name}"


def test_the_tutorials_python_example_runs(tmp_path):
    install_distribution("psmkit_example", tmp_path / "site")
    [code] = [block for block in re.findall(r"```python\n(.*?)```", section("Install it and use it"), flags=re.S)]
    environment = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=environment, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.strip().splitlines()[-1]) > 0  # the learned weight of gentle_arrival[4]


@pytest.mark.parametrize("kind", list(KINDS))
def test_the_kinds_table_is_the_interface(kind):
    rows = {row[0]: row for row in table(section("The kinds"))}
    _, base_name, add, must, may = rows[kind]
    base = KINDS[kind]
    assert base_name == f"`psmkit.{base.__name__}`" and add == f"`add_{kind}`"
    assert names(must) - {"LearnedWeights", "LinearConstraints", "lower", "self"} == set(base.__abstractmethods__) | REQUIRED_ATTRIBUTES.get(kind, set())
    declared = names(may) - {"CONSTRAINT_WAYS", "LEARNING_CAPABILITIES", "LimitReport", "rows", "path_rows", "phase_speed", "None"}
    assert declared == capabilities(base, kind)


def test_the_family_table_is_the_objective_interface():
    base = KINDS["objective"]
    members = {names(row[0]).pop() for row in table(section("Writing a family from scratch"))}
    assert members == capabilities(base, "objective") | set(base.__abstractmethods__)
    assert "expert_value" not in base.__abstractmethods__  # the page says only fit is required


def test_the_contract_table_is_psmkit_testing():
    rows = table(section("Testing your plugin"))
    documented = {(kind, names(check).pop()) for kind, check, _ in rows}
    assert documented == {(kind, check) for kind, checks in CONTRACTS.items() for check in checks}
    with_partner = {(kind, names(check).pop()) for kind, check, _ in rows if "@" in check}
    assert with_partner == set(PARTNERS)
