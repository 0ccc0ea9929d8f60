"""Benchmark of the ``robot_limits`` constraint set.

1. Building the torque rows (``tau = a u + b xdot^2 + g`` by three ``rnea``
   calls per phase, then the rows on the PSM's timing parameters) against the
   size of the phase grid.
2. Planning time (``PhaseSpaceModel.plan``: both QP stages and the fine-grid
   checks) without robot limits, with slack ones, and with binding ones.

Ratios are measured in one run. Usage::

    python benchmarks/bench_robot_limits.py [--exercise lateral_raise] [--robot arm4] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import psmkit
from psmkit_plugins.robot_limits import RobotLimits


def median_time(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        call()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--exercise", default="lateral_raise")
    parser.add_argument("--robot", default="arm4")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    demos = psmkit.load_dataset("synthetic", exercise=args.exercise)
    trained = psmkit.train(psmkit.training_set(demos), evaluator=None, learner="uniform")
    model, demo = trained.model, demos[3]
    plan = model.plan(demo.q[0], demo.q[-1])
    print(f"psmkit robot_limits benchmark: {args.exercise}, robot {args.robot}, median of {args.repeats}")

    print("\n1. torque rows (4 joints): build time against the phase-grid size")
    torque_only = RobotLimits(args.robot, position=False, velocity=False, acceleration=False)
    base = None
    print(f"{'phases':>8} {'build [ms]':>11} {'per phase [us]':>15} {'ratio':>7}")
    for size in (50, 100, 200, 400, 800, 1600):
        grid = np.linspace(plan.x_start, plan.x_goal, size + 1)[1:]
        context = {"model": model, "grid": grid, "path": plan.joint_path, "phase_axes": plan.V}
        elapsed = median_time(lambda c=context: torque_only.build(plan.space, c), args.repeats)
        base = base or elapsed
        print(f"{size:>8} {1e3 * elapsed:>11.2f} {1e6 * elapsed / size:>15.1f} {elapsed / base:>7.2f}")

    print("\n2. planning time (both stages and the fine-grid checks)")
    cases = [
        ("no robot limits", []),
        ("robot_limits, slack", [RobotLimits(args.robot)]),
        ("robot_limits, velocity x0.5 binds", [RobotLimits(args.robot, velocity_scale=0.5)]),
        ("robot_limits, vel+acc x0.6 bind", [RobotLimits(args.robot, velocity_scale=0.6, acceleration_scale=0.6)]),
    ]
    reference = None
    print(f"{'case':<36} {'plan [ms]':>10} {'ratio':>7} {'stages':>14} {'QP rows':>8} {'duration [s]':>13}")
    for label, constraints in cases:
        result = model.plan(demo.q[0], demo.q[-1], constraints=constraints)
        elapsed = median_time(lambda c=constraints: model.plan(demo.q[0], demo.q[-1], constraints=c), args.repeats)
        reference = reference or elapsed
        stages = "+".join(result.info["stages"])
        print(
            f"{label:<36} {1e3 * elapsed:>10.1f} {elapsed / reference:>7.2f} {stages:>14} "
            f"{result.info['qp_rows']:>8} {result.duration:>13.3f}"
        )


if __name__ == "__main__":
    main()
