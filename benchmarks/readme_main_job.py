"""Run the README's main job and show (or write) its terminal output and wall time.

    python benchmarks/readme_main_job.py                 # print what the README would show
    python benchmarks/readme_main_job.py --write-docs    # and write it into README.md
    python benchmarks/readme_main_job.py -- dataset=uiprmd dataset.root=PATH --block own-recordings

A script, not a test. It runs ``psmkit run`` (with the given overrides) in a
temporary run directory, keeps what a user sees once the progress bar is gone
(the tables, the summary lines), replaces the run directory by
``outputs/<date>/<time>`` and times the whole command. ``--write-docs`` writes
the output into the block ``main-job`` of README.md (or ``--block``'s), and
the wall time into the block ``<block>-time``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from docs_blocks import write_block  # noqa: E402

#: The README blocks this script writes: each run's output and its wall time.
BLOCKS = ("main-job", "main-job-time", "own-recordings", "own-recordings-time")
#: The run directory, replaced by ``outputs/<date>/<time>`` in the output shown.
RUN_DIR = "outputs/DATE/TIME"
#: A table's border starts with a box-drawing corner; a progress bar's last state starts with its label.
TABLE_BORDER = tuple("┏┡┗└┌├╇")


def _progress(line: str) -> bool:
    """A progress bar's line (its bar drawn with heavy horizontals, not a table border)."""
    return ("━" in line or "╺" in line or "╸" in line) and not line.lstrip().startswith(TABLE_BORDER)


def run(overrides: list[str]) -> tuple[str, float]:
    """The command's kept output and its wall time [s]."""
    with tempfile.TemporaryDirectory() as directory:
        # the psmkit of this interpreter's environment, as a user's shell would find it
        beside = Path(sys.executable).parent / "psmkit"
        # a run directory named like Hydra's default, relative to the working directory as a user's is
        command = [str(beside) if beside.exists() else "psmkit", "run", *overrides, f"hydra.run.dir={RUN_DIR}"]
        environment = {**os.environ, "COLUMNS": "100", "TERM": "dumb"}
        began = time.perf_counter()
        result = subprocess.run(command, capture_output=True, text=True, env=environment, cwd=directory, check=False)
        wall = time.perf_counter() - began
        if result.returncode != 0:
            raise SystemExit(f"psmkit run failed ({result.returncode}):\n{result.stderr[-3000:]}")
        lines = [line.rstrip() for line in result.stdout.replace(RUN_DIR, "outputs/<date>/<time>").splitlines()]
    kept = [line for line in lines if line.strip() and not _progress(line)]
    return "\n".join(kept), wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("overrides", nargs="*", help="overrides of psmkit run")
    parser.add_argument("--block", default="main-job", help="README block to write (default main-job)")
    parser.add_argument("--write-docs", action="store_true", help="write the output into README.md")
    args = parser.parse_args(argv)
    output, wall = run(args.overrides)
    print(output)
    print(f"\nwall time {wall:.0f} s")
    if args.write_docs:
        if args.block not in BLOCKS[::2]:
            parser.error(f"--block must be one of {BLOCKS[::2]}")
        changed = write_block("README.md", "benchmarks/readme_main_job.py", args.block, f"```text\n{output}\n```")
        timing = f"about {wall / 60:.0f} minutes" if wall > 90 else f"about {wall:.0f} s"
        changed |= write_block("README.md", "benchmarks/readme_main_job.py", f"{args.block}-time", timing)
        print(f"README.md {args.block}: {'updated' if changed else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
