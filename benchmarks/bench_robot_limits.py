"""Benchmark of the ``robot_limits`` constraint set, and the tables of docs/robots.md.

1. Building the torque rows (``tau = a u + b xdot^2 + g`` by three ``rnea``
   calls per phase, then the rows on the PSM's timing parameters) against the
   size of the phase grid.
2. Planning time (``PhaseSpaceModel.plan``: both QP stages and the fine-grid
   checks) without robot limits, with slack ones, and with binding ones.
3. The docs tables (generated blocks of docs/robots.md, benchmarks/docs_blocks.py):

   - ``example``: the lateral raise on ``arm4`` without and with a gentler robot
     (``velocity_scale=0.5, acceleration_scale=0.5``), the verified peak of every
     joint and limit kind (the position cell: the angle, the range and the smaller
     margin to either end);
   - ``exercises``: every built-in exercise (the therapist's correct
     demonstrations' starts and goals) on ``arm4`` and ``panda`` at full
     limits: the largest fraction without and with ``robot_limits``, the
     stages the plans took, the longest durations, and the largest ratio of
     the rollout's peak acceleration to the plan's;
   - ``torque-edge``: ``torque_scale`` and ``payload_kg`` swept on the given
     robot down to where holding the goal is impossible: what holding the
     goal needs, and settled within limits or refused.

Ratios are measured in one run. Usage::

    python benchmarks/bench_robot_limits.py [--exercise lateral_raise] [--robot arm4] [--repeats 5]
    python benchmarks/bench_robot_limits.py --markdown      # only the docs tables, printed
    python benchmarks/bench_robot_limits.py --write-docs    # and written into docs/robots.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

import psmkit
from psmkit.errors import InfeasibleError
from psmkit_plugins.robot_limits import KINDS, UNITS, RobotLimits, limit_report
from psmkit_plugins.robot_model import load_robot
from psmkit_plugins.synthetic import EXERCISES

#: The page that holds this script's generated blocks.
DOCS_PAGE = "docs/robots.md"
SCRIPT = "benchmarks/bench_robot_limits.py"
#: The gentler robot of the ``example`` block.
GENTLE = {"velocity_scale": 0.5, "acceleration_scale": 0.5}
#: The sweeps of the ``torque-edge`` block (payload_kg 0.5 is arm4's published payload).
TORQUE_SCALES = (1.0, 0.6, 0.5, 0.45, 0.44, 0.437, 0.436, 0.43)
PAYLOADS = (0.0, 0.5, 1.5, 2.5, 2.6, 3.0)
#: The robots of the ``exercises`` block.
EXERCISE_ROBOTS = ("arm4", "panda")


def median_time(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        call()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def trained_on(exercise: str):
    """The psm trained on the therapist's demonstrations of ``exercise`` (uniform weights), and
    the correct demonstration whose start and goal the tables reproduce (``<exercise>/therapist/correct_01``)."""
    demos = psmkit.load_dataset("synthetic", exercise=exercise)
    trained = psmkit.train(psmkit.training_set(demos), evaluator=None, learner="uniform")
    demo = next(d for d in demos if d.name == f"{exercise}/therapist/correct_01")
    return trained, demo


# -- 1 and 2: timings ---------------------------------------------------------------------
def bench_rows(model, plan, robot: str, repeats: int) -> None:
    print("\n1. torque rows (4 joints): build time against the phase-grid size")
    torque_only = RobotLimits(robot, position=False, velocity=False, acceleration=False)
    base = None
    print(f"{'phases':>8} {'build [ms]':>11} {'per phase [us]':>15} {'ratio':>7}")
    for size in (50, 100, 200, 400, 800, 1600):
        grid = np.linspace(plan.x_start, plan.x_goal, size + 1)[1:]
        context = {
            "model": model, "grid": grid, "path": plan.joint_path, "phase_axes": plan.V,
            "x_range": (plan.x_start, plan.x_goal), "start_energy": plan.energy_start,
        }
        elapsed = median_time(lambda c=context: torque_only.build(plan.space, c), repeats)
        base = base or elapsed
        print(f"{size:>8} {1e3 * elapsed:>11.2f} {1e6 * elapsed / size:>15.1f} {elapsed / base:>7.2f}")


def bench_planning(model, demo, robot: str, repeats: int) -> None:
    print("\n2. planning time (both stages and the fine-grid checks)")
    cases = [
        ("no robot limits", []),
        ("robot_limits, slack", [RobotLimits(robot)]),
        ("robot_limits, velocity x0.5 binds", [RobotLimits(robot, velocity_scale=0.5)]),
        ("robot_limits, vel+acc x0.6 bind", [RobotLimits(robot, velocity_scale=0.6, acceleration_scale=0.6)]),
    ]
    reference = None
    print(f"{'case':<36} {'plan [ms]':>10} {'ratio':>7} {'stages':>14} {'QP rows':>8} {'duration [s]':>13}")
    for label, constraints in cases:
        result = model.plan(demo.q[0], demo.q[-1], constraints=constraints)
        elapsed = median_time(lambda c=constraints: model.plan(demo.q[0], demo.q[-1], constraints=c), repeats)
        reference = reference or elapsed
        stages = "+".join(result.info["stages"])
        print(
            f"{label:<36} {1e3 * elapsed:>10.1f} {elapsed / reference:>7.2f} {stages:>14} "
            f"{result.info['qp_rows']:>8} {result.duration:>13.3f}"
        )


# -- 3: the docs tables ---------------------------------------------------------------------
def cell(entry: dict) -> str:
    """One report cell: ``fraction (|peak|/limit)``; a position: the angle, the range and the smaller margin."""
    if "lower" in entry:
        return (
            f"{entry['fraction']:.3f} ({entry['peak']:.3g} in [{entry['lower']:.3g}, {entry['upper']:.3g}], "
            f"margin {entry['margin']:.3g})"
        )
    return f"{entry['fraction']:.3f} ({abs(entry['peak']):.3g}/{abs(entry['limit']):.3g})"


def report_markdown(report, title: str) -> str:
    """A :class:`psmkit.LimitReport` as a markdown table, one row per joint."""
    kinds = [k for k in KINDS if any(k in per for per in report.peaks.values())]
    lines = [f"**{title}** (largest fraction {report.worst():.3f}, duration {report.duration:.3f} s)", ""]
    lines.append("| joint | " + " | ".join(f"{k} [{UNITS[k]}]" for k in kinds) + " |")
    lines.append("|---" * (len(kinds) + 1) + "|")
    for joint, per in report.peaks.items():
        lines.append(f"| `{joint}` | " + " | ".join(cell(per[k]) for k in kinds) + " |")
    return "\n".join(lines)


def example_block(robot: str) -> str:
    trained, demo = trained_on("lateral_raise")
    model = load_robot(robot, trained.model.joint_names)
    limits = RobotLimits(robot, **GENTLE)
    free = psmkit.reproduce(trained, start=demo.q[0], goal=demo.q[-1])
    limited = psmkit.reproduce(trained, start=demo.q[0], goal=demo.q[-1], constraints=[limits])
    gentle = limits.enforced_limits(model)
    against = limit_report(free, model, limits=gentle)
    settings = ", ".join(f"`{k}={v}`" for k, v in GENTLE.items())
    return "\n\n".join([
        report_markdown(against, f"Without robot_limits, against the gentler limits ({settings})"),
        report_markdown(limited.info["verification"]["robot_limits"], f"With robot_limits {settings}"),
    ])


def _worst(reports) -> str:
    """The largest fraction over reports, with its kind and joint."""
    fraction, kind, joint = max(
        (e["fraction"], k, j) for report in reports for j, per in report.peaks.items() for k, e in per.items()
    )
    return f"{fraction:.3f} ({kind}, `{joint}`)"


def exercises_block(robots: tuple[str, ...] = EXERCISE_ROBOTS) -> str:
    lines = [
        "| exercise | robot | largest fraction without robot_limits | with robot_limits | stages "
        "| duration without / with [s] | peak acceleration, rollout / plan |",
        "|---|---|---|---|---|---|---|",
    ]
    for exercise in EXERCISES:
        trained, _ = trained_on(exercise)
        demos = [d for d in psmkit.load_dataset("synthetic", exercise=exercise) if d.name.startswith(f"{exercise}/therapist/correct_")]
        free = [psmkit.reproduce(trained, start=d.q[0], goal=d.q[-1]) for d in demos]
        ratio = max(np.abs(f.qdd[:-1]).max() / f.info["plan"].peak_acceleration() for f in free)
        for robot in robots:
            model = load_robot(robot, trained.model.joint_names)
            limited = [
                psmkit.reproduce(trained, start=d.q[0], goal=d.q[-1], constraints=[{"name": "robot_limits", "robot": robot}])
                for d in demos
            ]
            stages = sorted({"+".join(r.info["stages"]) for r in limited})
            lines.append(
                f"| {exercise} | {robot} | {_worst([limit_report(f, model) for f in free])} "
                f"| {_worst([r.info['verification']['robot_limits'] for r in limited])} | {', '.join(stages)} "
                f"| {max(f.duration for f in free):.3f} / {max(r.duration for r in limited):.3f} | {ratio:.3f} |"
            )
    return "\n".join(lines)


def _edge_case(trained, demo, torque_scale: float, payload_kg: float, robot: str) -> str:
    """One sweep row: what holding the goal needs, then settled (with its peak fractions) or the refusal."""
    model = load_robot({"name": robot, "payload_kg": payload_kg}, trained.model.joint_names)
    hold = np.abs(model.gravity(demo.q[-1])) / (torque_scale * model.torque_limit)
    j = int(np.argmax(hold))
    needs = f"{hold[j]:.3f} (`{model.joint_names[j]}`)"
    options = {"robot": {"name": robot, "payload_kg": payload_kg}, "torque_scale": torque_scale}
    try:
        result = psmkit.reproduce(trained, start=demo.q[0], goal=demo.q[-1], constraints=[{"name": "robot_limits", **options}])
    except InfeasibleError as error:
        text = str(error).split("; no timing")[0].removeprefix("robot_limits: ")
        return f"{needs} | InfeasibleError: {text} | | |"
    report = result.info["verification"]["robot_limits"]
    torque = max(per["torque"]["fraction"] for per in report.peaks.values())
    return f"{needs} | settled within every limit | {torque:.3f} | {report.worst():.3f} | {result.duration:.3f} |"


def torque_edge_block(robot: str) -> str:
    trained, demo = trained_on("lateral_raise")
    lines = [
        "| torque_scale | payload_kg | holding the goal, fraction of the torque limit | outcome "
        "| largest torque fraction in the rollout | largest fraction | duration [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for scale in TORQUE_SCALES:
        lines.append(f"| {scale:g} | 0.5 | " + _edge_case(trained, demo, scale, 0.5, robot))
    for kg in PAYLOADS:
        lines.append(f"| 1 | {kg:g} | " + _edge_case(trained, demo, 1.0, kg, robot))
    return "\n".join(lines)


def docs_tables(robot: str) -> dict[str, str]:
    """Each generated block of docs/robots.md: ``{block: markdown}``."""
    return {"example": example_block(robot), "exercises": exercises_block(), "torque-edge": torque_edge_block(robot)}


def write_docs(tables: dict[str, str]) -> None:
    """Write each table into its generated block of docs/robots.md."""
    from docs_blocks import write_block

    for block, markdown in tables.items():
        changed = write_block(DOCS_PAGE, SCRIPT, block, markdown)
        print(f"{DOCS_PAGE}: {block} {'updated' if changed else 'unchanged'}", file=sys.stderr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--exercise", default="lateral_raise")
    parser.add_argument("--robot", default="arm4")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--markdown", action="store_true", help="print only the docs tables (markdown)")
    parser.add_argument("--write-docs", action="store_true", help="write the docs tables into their blocks in docs/robots.md")
    args = parser.parse_args()

    if not (args.markdown or args.write_docs):
        trained, demo = trained_on(args.exercise)
        model = trained.model
        plan = model.plan(demo.q[0], demo.q[-1])
        print(f"psmkit robot_limits benchmark: {args.exercise}, robot {args.robot}, median of {args.repeats}")
        bench_rows(model, plan, args.robot, args.repeats)
        bench_planning(model, demo, args.robot, args.repeats)
        print("\n3. the docs tables")
    tables = docs_tables(args.robot)
    for block, markdown in tables.items():
        print(f"\n<!-- {block} -->\n{markdown}")
    if args.write_docs:
        write_docs(tables)


if __name__ == "__main__":
    main()
