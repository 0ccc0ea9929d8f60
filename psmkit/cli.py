"""The ``psmkit`` command line.

::

    psmkit train [OVERRIDES]                  train on a dataset, save the model in the run directory
    psmkit evaluate model_path=DIR [OVERRIDES] grade a dataset's demonstrations with a saved model
    psmkit reproduce model_path=DIR [demo_index=N] [constraints=NAME]
                                              reproduce from a demonstration's start to its goal
    psmkit replay model_path=DIR [demo_index=N] [speed=1.0]
                                              grade a recording sample by sample, live, then offline
    psmkit run [OVERRIDES]                    the main job: train and grade each exercise, write a report
    psmkit summarize DIR                      gather the metrics.json files under DIR into one table
    psmkit plugins [--json] [-v]              list registered plugins, and those that failed to load
    psmkit plugins --check [--only NAME]      run the plugin contract tests (psmkit.testing) over them

``train``, ``evaluate``, ``reproduce``, ``replay`` and ``run`` are Hydra apps composed
from the config groups in ``conf/`` (installed as the package
``psmkit_conf``): overrides such as ``model=dmp dataset.exercise=scaption``,
multirun (``-m evaluator.tolerance_scale=0.5,1,2``), ``--cfg job``, ``--help``
and ``hydra/launcher=joblib`` work as in any Hydra app. Each run writes
into Hydra's run directory (``outputs/<date>/<time>``, or
``multirun/<date>/<time>/<job>`` for sweeps). ``summarize`` and ``plugins``
need no Hydra.

The commands only compose and print: the work is done by
:mod:`psmkit.runconfig` and :mod:`psmkit.job` on plain dicts.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import re
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from psmkit.errors import PluginLoadWarning, PsmkitError, UnsafeConfigError
from psmkit.registry import Registry, load_registry

__all__ = ["main", "CONFIG_PATH", "CONFIG_NAME", "HYDRA_COMMANDS"]

#: Where Hydra finds the config groups: the installed package ``psmkit_conf``.
CONFIG_PATH = "pkg://psmkit_conf"
CONFIG_NAME = "config"

USAGE = __doc__.split("::", 1)[1].split("``train``", 1)[0].rstrip()


def _console(stderr: bool = False) -> Any:
    from rich.console import Console

    # markup off: names and messages hold brackets (discomfort[lateral_1][0], exercises=[a,b])
    return Console(stderr=stderr, highlight=False, markup=False)


def _shown(path: Path) -> str:
    """``path`` relative to the working directory where it lies below it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _train(
    config: dict[str, Any], output_dir: Path, overrides: Sequence[str], registry: Registry
) -> None:
    from rich.table import Table

    from psmkit.api import training_set
    from psmkit.runconfig import load_dataset_from_config, train_from_config

    console = _console()
    demos = load_dataset_from_config(config, registry=registry)
    trained = train_from_config(
        config, demos, registry=registry, fallback_evaluator=not _overrides_group(overrides, "evaluator")
    )
    path = trained.save(output_dir / "model")
    table = Table(title="trained", show_header=False)
    table.add_row("model", trained.model.name)
    table.add_row("joints", ", ".join(trained.joint_names))
    table.add_row("training demonstrations", str(len(training_set(demos))))
    if trained.weights is not None:
        state = "" if trained.weights.converged else " (not converged)"
        table.add_row(
            "reproduction weights", f"{len(trained.weights.weights)} bases, learner {trained.weights.learner}{state}"
        )
    table.add_row("evaluator", trained.evaluator.name if trained.evaluator else "none")
    grading = trained.evaluator.grading_weights() if trained.evaluator else None
    if grading:
        table.add_row("grading weights", grading)
    console.print(table)
    print(f"model saved to {_shown(path)}")
    # the model records its dataset settings, and evaluate grades those unless told otherwise
    print(f"grade with it:  psmkit evaluate model_path={_shown(path)}")


def _overrides_group(overrides: Sequence[str], group: str) -> bool:
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key == group or key.startswith(group + "."):
            return True
    return False


def _model_dataset(config: dict[str, Any], trained: Any, overrides: Sequence[str]) -> dict[str, Any]:
    """The config grading the dataset recorded with the model unless the user chose another."""
    from psmkit.runconfig import dataset_for_model

    config, note = dataset_for_model(config, trained, [o.split("=", 1)[0] for o in overrides])
    if note:
        print(note)
    return config


def _evaluate(
    config: dict[str, Any], output_dir: Path, overrides: Sequence[str], registry: Registry
) -> None:
    from rich.table import Table

    from psmkit.metrics import auroc
    from psmkit.results import evaluation_rows, write_evaluations
    from psmkit.runconfig import (
        evaluate_from_config,
        load_dataset_from_config,
        load_model_from_config,
    )

    console = _console()
    trained = load_model_from_config(config, registry=registry)
    config = _model_dataset(config, trained, overrides)
    demos = load_dataset_from_config(config, registry=registry)
    evaluations = evaluate_from_config(
        config,
        trained,
        demos,
        use_config_evaluator=_overrides_group(overrides, "evaluator"),
        registry=registry,
    )
    rows = evaluation_rows(evaluations)
    table = Table(title=f"penalties ({len(rows)} demonstrations)")
    table.add_column("demonstration", overflow="fold")
    table.add_column("label")
    table.add_column("penalty", justify="right")
    table.add_column("top feedback")
    for row in rows:
        table.add_row(row["demonstration"], row["label"], f"{row['penalty']:.4g}", row["top_feedback"])
    console.print(table)
    penalties: dict[str, list[float]] = {}
    for row in rows:
        penalties.setdefault(row["label"], []).append(row["penalty"])
    score = auroc(penalties.get("correct", []), penalties.get("erroneous", []))
    if score is not None:
        console.print(f"AUROC correct vs erroneous: {score:.3f}")
    csv_path, json_path = write_evaluations(evaluations, output_dir, rows)
    print(f"wrote {_shown(csv_path)} and {_shown(json_path)}")


def _reproduce(
    config: dict[str, Any], output_dir: Path, overrides: Sequence[str], registry: Registry
) -> None:
    import numpy as np

    from psmkit.results import write_trajectory_csv
    from psmkit.runconfig import (
        load_dataset_from_config,
        load_model_from_config,
        reproduce_from_config,
    )

    console = _console()
    trained = load_model_from_config(config, registry=registry)
    config = _model_dataset(config, trained, overrides)
    demos = load_dataset_from_config(config, registry=registry)
    trajectory, demo = reproduce_from_config(config, trained, demos, registry=registry)
    path = write_trajectory_csv(trajectory, output_dir / "trajectory.csv")
    goal_error = float(np.max(np.abs(trajectory.q[-1] - demo.q[-1])))
    constraints = ", ".join(c["name"] for c in config.get("constraints") or []) or "none"
    console.print(
        f"reproduced {demo.name!r} (start and goal from demo_index={config.get('demo_index', 0)}) "
        f"with constraints: {constraints}"
    )
    console.print(
        f"duration {trajectory.duration:.3f} s (demonstration {demo.duration:.3f} s), "
        f"{len(trajectory.t)} samples, largest final joint error {goal_error:.4g} rad"
    )
    for report in (trajectory.info.get("verification") or {}).values():
        print(report.table())  # plain: a rich console would wrap the wide table
    print(f"trajectory written to {_shown(path)}")


def _replay_view(grader: Any, state: Any, demo: Any, messages: Sequence[Any]) -> Any:
    """The live view: the movement's progress, each group's running penalty against its threshold, the messages."""
    from rich.console import Group
    from rich.progress_bar import ProgressBar
    from rich.table import Table
    from rich.text import Text

    head = Table.grid(padding=(0, 1))
    head.add_row(Text(f"{demo.name}  t = {state.t:6.2f} s  of {demo.t[-1]:.2f} s", style="bold"))
    bar = ProgressBar(total=1.0, completed=min(state.progress, 1.0), width=40)
    line = Table.grid()
    line.add_row("progress ", bar, f" {state.progress:5.0%}" + ("  (at rest)" if state.settled else ""))
    head.add_row(line)
    groups = Table(box=None, padding=(0, 1), show_edge=False)
    for column in ("group", "penalty / threshold", "penalty", "threshold"):
        groups.add_column(column, justify="left" if column in ("group", "penalty / threshold") else "right")
    for group, value in state.breakdown.items():
        threshold = grader.thresholds.get(group)
        if threshold is None:
            continue
        over = value > threshold
        shown = ProgressBar(total=1.5, completed=min(value / threshold, 1.5), width=30,
                            complete_style="red" if over else "green")
        summed = "" if group in grader.groups else " (not summed)"
        groups.add_row(group + summed, shown, f"{value:.3f}", f"{threshold:.3f}")
    lines = [Text(f"total {state.penalty:.3f}")]
    lines += [Text(f"{m.t:6.2f} s  {m.progress:4.0%}  {m.text}", style="yellow") for m in messages]
    return Group(head, groups, *lines)


def _replay(
    config: dict[str, Any], output_dir: Path, overrides: Sequence[str], registry: Registry
) -> None:
    import time

    from rich.live import Live
    from rich.table import Table

    from psmkit.errors import ConfigError
    from psmkit.runconfig import load_dataset_from_config, load_model_from_config
    from psmkit.streaming import samples, stream

    speed = config.get("speed", 1.0)
    if not isinstance(speed, int | float) or isinstance(speed, bool) or not speed >= 0:
        raise ConfigError(f"speed must be a number >= 0 (1 real time, 0 as fast as possible), got {speed!r}")
    console = _console()
    trained = load_model_from_config(config, registry=registry)
    config = _model_dataset(config, trained, overrides)
    demos = load_dataset_from_config(config, registry=registry)
    index = config.get("demo_index", 0)
    if not isinstance(index, int) or not 0 <= index < len(demos):
        raise ConfigError(f"demo_index={index!r} does not name one of the dataset's {len(demos)} demonstrations")
    demo = demos[index]
    grader = stream(trained, name=demo.name, label=demo.label, metadata=demo.metadata,
                    smoothing_window_s=demo.smoothing_window_s)
    messages: list[Any] = []
    state = None
    began = time.perf_counter()
    shown = began
    with Live(console=console, auto_refresh=False, transient=False) as live:
        for t, q, signals in samples(demo):
            if speed > 0:
                delay = (t - float(demo.t[0])) / speed - (time.perf_counter() - began)
                if delay > 0:
                    time.sleep(delay)
            state = grader.update(t, q, signals)
            messages.extend(state.messages)
            now = time.perf_counter()
            if state.messages or now - shown >= 0.05:
                live.update(_replay_view(grader, state, demo, messages), refresh=True)
                shown = now
        live.update(_replay_view(grader, state, demo, messages), refresh=True)
    console.print()
    evaluation = grader.finish()
    table = Table(title=f"{demo.name}: the stream at its last sample beside the offline grade")
    for column in ("group", "stream", "offline", "threshold"):
        table.add_column(column, justify="left" if column == "group" else "right")
    for group, value in evaluation.breakdown.items():
        threshold = grader.thresholds.get(group)
        table.add_row(group, f"{state.breakdown.get(group, float('nan')):.3f}", f"{value:.3f}",
                      "" if threshold is None else f"{threshold:.3f}")
    table.add_row("total", f"{state.penalty:.3f}", f"{evaluation.penalty:.3f}", "")
    console.print(table)
    console.print("offline feedback: " + ("; ".join(evaluation.feedback) or "none"))
    console.print("streamed: " + ("; ".join(f"{m.text} ({m.t:.2f} s, {m.progress:.0%})" for m in messages) or "none"))
    record = {
        "demonstration": demo.name,
        "label": demo.label,
        "duration_s": demo.duration,
        "samples": demo.n_samples,
        "speed": speed,
        "messages": [{"group": m.group, "text": m.text, "t": m.t, "progress": m.progress} for m in messages],
        "stream_penalty": state.penalty,
        "stream_breakdown": state.breakdown,
        "offline": evaluation.to_json(),
    }
    path = output_dir / "replay.json"
    path.write_text(json.dumps(record, indent=2))
    console.print(f"wrote {_shown(path)}")


def _run(
    config: dict[str, Any], output_dir: Path, overrides: Sequence[str], registry: Registry
) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from psmkit.job import METRICS_FILE, REPORT_FILE, run_experiment

    console = _console()
    with Progress(
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeElapsedColumn(),
        console=console,
    ) as progress:
        task = progress.add_task("psmkit run: starting", total=None)

        def report(description: str, completed: int, total: int) -> None:
            progress.update(task, description=description, completed=completed, total=total)

        metrics = run_experiment(
            config, output_dir, registry=registry, progress=report,
            fallback_evaluator=not _overrides_group(overrides, "evaluator"),
        )
    labels = metrics["labels"]
    table = Table(title=f"psmkit run {metrics['experiment']}: AUROC {labels['negative']} vs {labels['positive']}")
    for column in ("exercise", "AUROC", f"mean penalty {labels['negative']}", f"mean penalty {labels['positive']}", "train [s]"):
        table.add_column(column, justify="left" if column == "exercise" else "right")
    for exercise, result in metrics["exercises"].items():
        means = result["mean_penalty"]
        table.add_row(
            exercise,
            "n/a" if result["auroc"] is None else f"{result['auroc']:.3f}",
            f"{means.get(labels['negative'], float('nan')):.4g}",
            f"{means.get(labels['positive'], float('nan')):.4g}",
            f"{result['timings_s']['train']:.2f}",
        )
    console.print(table)
    mean = metrics["mean_auroc"]
    console.print(f"mean AUROC {'n/a' if mean is None else f'{mean:.3f}'}")
    summary = metrics.get("summary") or {}
    # two narrow tables (they fit 80 columns); every number is in metrics.json
    if summary.get("rmse"):
        overview = Table(title="reproduction: means over exercises")
        for column in ("model", "RMSE [rad]", "DTW", "duration [s]"):
            overview.add_column(column, justify="left" if column == "model" else "right")
        for name in summary["rmse"]:
            overview.add_row(name, *(f"{summary[key][name]:.4g}" if name in summary.get(key, {}) else "" for key in ("rmse", "dtw", "duration")))
        console.print(overview)
    if summary.get("auroc"):
        overview = Table(title="grading: AUROC, means over exercises")
        keys = [k for k in ("auroc", "auroc_within", "auroc_cross", "auroc_cohort") if summary.get(k)]
        labels = {"auroc": "all graded", "auroc_within": "within", "auroc_cross": "cross", "auroc_cohort": "cohort"}
        for column in ("evaluator", *(labels[k] for k in keys)):
            overview.add_column(column, justify="left" if column == "evaluator" else "right")
        for name in summary["auroc"]:
            overview.add_row(name, *(f"{summary[key][name]:.3f}" if name in summary.get(key, {}) else "" for key in keys))
        console.print(overview)
    if summary:
        limited = summary.get("limited_duration", {})
        if limited:
            console.print(
                "mean duration [s] under limits: " + ", ".join(f"{name} {value:.3g}" for name, value in limited.items())
            )
    # plain prints: a terminal of any width keeps paths whole, ready to paste
    print(f"report: {_shown(output_dir / REPORT_FILE)}  html: {_shown(output_dir / 'report.html')}")
    print(f"metrics: {_shown(output_dir / METRICS_FILE)}")


HydraTask = Callable[[dict[str, Any], Path, Sequence[str], Registry], None]

#: The Hydra apps, by subcommand.
HYDRA_COMMANDS: dict[str, HydraTask] = {
    "train": _train,
    "evaluate": _evaluate,
    "reproduce": _reproduce,
    "replay": _replay,
    "run": _run,
}


def _hydra_app(command: str) -> Callable[[], Any]:
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode
    from omegaconf import DictConfig

    from psmkit.hydra_guard import resolved

    work = HYDRA_COMMANDS[command]

    def task(cfg: DictConfig) -> None:
        runtime = HydraConfig.get()
        try:
            config = resolved(cfg)
            registry = load_registry()
            work(config, Path(runtime.runtime.output_dir), list(runtime.overrides.task), registry)
        except PsmkitError as error:
            if runtime.mode == RunMode.MULTIRUN:
                raise  # Hydra reports the failing job of a sweep
            _console(stderr=True).print(f"psmkit {command}: {type(error).__name__}: {error}", style="red")
            raise SystemExit(1) from error

    return hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name=CONFIG_NAME)(task)


#: What each Hydra command does, printed above Hydra's list of groups and keys by ``--help``.
COMMAND_HELP: dict[str, str] = {
    "train": """psmkit train: learn a model from a dataset's therapist demonstrations and save it.

Writes model/ (model.json and arrays) into the run directory and prints the
command that grades with it. Choose the pieces with group=option:
  psmkit train dataset.exercise=scaption
  psmkit train model=dmp evaluator=dtw
  psmkit train dataset=uiprmd dataset.root=/data/UI-PRMD dataset.movement=m07""",
    "evaluate": """psmkit evaluate: grade every demonstration of a dataset with a saved model.

Needs model_path=DIR (the model/ folder that train wrote). Grades the dataset the
model was trained on unless dataset keys are given; prints each penalty and its top
feedback, the AUROC of correct against erroneous, and writes evaluations.csv/.json.
  psmkit evaluate model_path=outputs/<date>/<time>/model
  psmkit evaluate model_path=DIR evaluator=dtw      (fits another evaluator afresh)""",
    "reproduce": """psmkit reproduce: move from a demonstration's first pose to its last with a saved model.

Needs model_path=DIR. demo_index=N chooses the demonstration; constraints= adds
limits (phase_velocity_limit, robot_limits) and prints the peak-to-limit table.
Writes trajectory.csv (time [s], joint angles [rad]).
  psmkit reproduce model_path=DIR demo_index=3 constraints=robot_limits""",
    "replay": """psmkit replay: grade one recording sample by sample, as a live session would.

Needs model_path=DIR. demo_index=N chooses the recording; speed=1.0 replays in real
time, speed=0 as fast as possible. Shows each message as it is emitted, then the
offline grade of the whole recording.
  psmkit replay model_path=DIR demo_index=5 speed=0""",
    "run": """psmkit run: the main job. For each exercise of the dataset: learn from the therapist,
reproduce the demonstrations (against the DMP and GMM baselines), grade every correct and
erroneous execution (against the DTW and GMM-likelihood baselines, within a person, across
people and on a cohort), then write report.md, report.html, metrics.json and figures/.
  psmkit run                                     the built-in set, about a minute
  psmkit run experiment=quick                    one exercise, a few seconds
  psmkit run dataset=uiprmd dataset.root=/data/UI-PRMD
  psmkit run -m evaluator.tolerance_scale=0.5,1,2   a sweep; then psmkit summarize multirun/...""",
}


# Hydra's options that take a value (the next token, unless given as --option=value).
_HYDRA_VALUE_OPTIONS = {
    "--cfg", "-c", "--package", "-p", "--config-path", "-cp", "--config-name", "-cn",
    "--config-dir", "-cd", "--experimental-rerun",
}
_HYDRA_INFO_CHOICES = {"all", "config", "defaults", "defaults-tree", "plugins", "searchpath"}


def _split_hydra_arguments(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Hydra's options (with their values) apart from the overrides, each in order.

    Hydra's parser takes overrides as one run of positionals, so
    ``a=b --cfg job`` followed by more overrides is "unrecognized arguments";
    psmkit hands Hydra the options first and every override after them.
    """
    options: list[str] = []
    overrides: list[str] = []
    tokens = list(argv)
    index = 0
    while index < len(tokens):
        token = tokens[index]
        if token.startswith("-"):  # an override starts with a key, a '+' or a '~'
            options.append(token)
            takes_value = token in _HYDRA_VALUE_OPTIONS
            optional = token in ("--info", "-i") and index + 1 < len(tokens) and tokens[index + 1] in _HYDRA_INFO_CHOICES
            if (takes_value or optional) and index + 1 < len(tokens):
                options.append(tokens[index + 1])
                index += 1
        else:
            overrides.append(token)
        index += 1
    return options, overrides


def _run_hydra(command: str, argv: list[str]) -> int:
    try:
        app = _hydra_app(command)
    except ImportError as error:
        print(f"psmkit {command} needs Hydra ({error}); install it: pip install hydra-core", file=sys.stderr)
        return 2
    options, overrides = _split_hydra_arguments(argv)
    if not any(a.startswith("hydra.job.name=") for a in overrides):
        overrides.append(f"hydra.job.name={command}")
    if {"--help", "-h"} & set(options):
        print(COMMAND_HELP[command] + "\n")
        overrides.append("hydra.help.header='Its options: group=option chooses a plugin, key=value sets an option.'")
    saved_argv = sys.argv
    sys.argv = [f"psmkit {command}", *options, *overrides]
    try:
        from psmkit.hydra_guard import guarded

        with guarded():  # no config composed here can make Hydra run a callable
            app()
    except PsmkitError as error:  # the guard cannot hold on this Hydra, or HYDRA_FULL_ERROR is set
        print(f"psmkit {command}: {type(error).__name__}: {error}", file=sys.stderr)
        return 1 if isinstance(error, UnsafeConfigError) else 2
    except SystemExit as stop:
        code = stop.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    finally:
        sys.argv = saved_argv
    return 0


# ------------------------------------------------------------------ plain commands


def _plugins(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="psmkit plugins",
        description="List every registered plugin by kind, with its distribution and version, "
        "and every plugin that failed to load. With --check, run the contract tests of "
        "psmkit.testing over them instead: a table of checks passed per plugin, and each "
        "failure with the plugin, the contract and the reason (exit code 1 if any fails).",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument(
        "-v", "--verbose", action="store_true",
        help="also show each plugin's class; with --check, why checks do not apply and each failure's traceback",
    )
    parser.add_argument("--check", action="store_true", help="run the plugin contract tests (psmkit.testing)")
    parser.add_argument(
        "--only", action="append", metavar="NAME",
        help="with --check: only these plugins (a registered name, kind:name, or an entry-point name); repeatable",
    )
    options = parser.parse_args(argv)
    if options.only and not options.check:
        parser.error("--only goes with --check")
    from psmkit.registry import KINDS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PluginLoadWarning)  # failures are listed below instead
        registry = load_registry()
    if options.check:
        return _check_plugins(registry, options)
    registrations = registry.registrations()
    if options.json:
        document = {
            "plugins": [
                {
                    "kind": r.kind,
                    "name": r.name,
                    "class": f"{r.cls.__module__}.{r.cls.__qualname__}",
                    "plugin": r.plugin,
                    "distribution": r.distribution,
                    "version": r.version,
                    "builtin": r.builtin,
                }
                for r in registrations
            ],
            "failures": [vars(f) for f in registry.failures],
        }
        print(json.dumps(document, indent=2))
        return 0
    from rich.table import Table

    console = _console()
    table = Table(title=f"{len(registrations)} registered plugins", title_justify="left", box=None)
    for column in ("kind", "name", "distribution", "via"):
        table.add_column(column, no_wrap=True)
    if options.verbose:
        table.add_column("class", overflow="fold")
    for kind in KINDS:
        entries = registry.registrations(kind) or [None]
        for row, r in enumerate(entries):
            label = kind if row == 0 else ""
            if r is None:
                table.add_row(*[label, "(none)", "", "", ""][: len(table.columns)])
                continue
            via = "built-in" if r.builtin else f"entry point {r.plugin}"
            where = f"{r.cls.__module__}.{r.cls.__qualname__}"
            cells = [label, r.name, f"{r.distribution or '?'} {r.version}".strip(), via, where]
            table.add_row(*cells[: len(table.columns)])
    console = _console()
    console.print(table)
    if registry.failures:
        table = Table(title=f"failed to load ({len(registry.failures)})", title_justify="left", style="red")
        for column in ("plugin", "distribution", "version", "error"):
            table.add_column(column, overflow="fold")
        for failure in registry.failures:
            table.add_row(failure.plugin, failure.distribution or "-", failure.version or "-", failure.error)
        console.print(table)
    else:
        console.print("no plugin failed to load")
    return 0


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    """Send what runs inside to stderr, also what compiled code writes to file descriptor 1,
    so that stdout holds only the report (a table, or JSON)."""
    sys.stdout.flush()
    try:
        descriptor = sys.stdout.fileno()
        sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (captured output)
        with contextlib.redirect_stdout(sys.stderr):
            yield
        return
    saved = os.dup(descriptor)
    try:
        os.dup2(sys.stderr.fileno(), descriptor)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, descriptor)
        os.close(saved)


def _check_plugins(registry: Registry, options: argparse.Namespace) -> int:
    """``psmkit plugins --check``: the contract tests over the registered plugins."""
    import time

    from rich.table import Table

    from psmkit.testing import format_traceback, run_contracts

    console = _console()
    began = time.perf_counter()
    with warnings.catch_warnings(), _stdout_to_stderr():
        # Plugins' warnings and prints (solver banners) on the small inputs are not the report.
        warnings.simplefilter("ignore")
        outcomes = run_contracts(registry, only=options.only)
    elapsed = time.perf_counter() - began
    if not outcomes:
        print(f"psmkit plugins --check: no registered plugin matches {options.only}", file=sys.stderr)
        return 2
    plugins: dict[tuple[str, str], list[Any]] = {}
    for outcome in outcomes:
        plugins.setdefault((outcome.case.kind, outcome.case.name), []).append(outcome)
    failed = [o for o in outcomes if o.status == "failed"]
    if options.json:
        document = {
            "plugins": [
                {
                    "kind": kind, "name": name, "origin": results[0].origin,
                    "passed": sum(o.status == "passed" for o in results),
                    "applicable": sum(o.status != "n/a" for o in results),
                    "checks": [
                        {"case": o.case.id, "status": o.status, "message": o.message, "seconds": round(o.seconds, 3)}
                        for o in results
                    ],
                }
                for (kind, name), results in plugins.items()
            ],
            "failures": [o.describe() for o in failed],
            "seconds": round(elapsed, 1),
        }
        print(json.dumps(document, indent=2))
        return 1 if failed else 0
    table = Table(title=f"contract checks of {len(plugins)} plugin{'' if len(plugins) == 1 else 's'}", title_justify="left", box=None)
    for column in ("plugin", "kind", "passed", "n/a", "from"):
        table.add_column(column, no_wrap=column != "from")
    for (kind, name), results in plugins.items():
        passed = sum(o.status == "passed" for o in results)
        applicable = sum(o.status != "n/a" for o in results)
        style = "red" if passed < applicable else None
        table.add_row(
            name, kind, f"{passed}/{applicable}", str(len(results) - applicable) if applicable < len(results) else "",
            results[0].origin, style=style,
        )
    console.print(table)
    if options.verbose:
        for outcome in outcomes:
            if outcome.status == "n/a":
                console.print(f"n/a  {outcome.case.id}: {outcome.message}")
    for outcome in failed:
        console.print(f"FAILED {outcome.case.id}: {outcome.describe()}", style="red")
        if options.verbose:
            console.print(format_traceback(outcome))
    summary = (
        f"{sum(o.status == 'passed' for o in outcomes)} passed, {len(failed)} failed, "
        f"{sum(o.status == 'n/a' for o in outcomes)} n/a in {elapsed:.1f} s"
    )
    console.print(summary, style="red" if failed else None)
    return 1 if failed else 0


def _summarize(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="psmkit summarize",
        description="Gather the metrics.json files of `psmkit run` jobs under DIR (e.g. a multirun "
        "directory) into one table, printed and written to DIR/summary.csv.",
    )
    parser.add_argument("directory", type=Path, help="a run or multirun directory")
    options = parser.parse_args(argv)
    import yaml
    from rich.table import Table

    directory: Path = options.directory
    found = sorted(directory.rglob("metrics.json"))
    if not found:
        print(f"psmkit summarize: no metrics.json under {directory}; run `psmkit run` (or `psmkit run -m ...`) first", file=sys.stderr)
        return 1
    rows: list[dict[str, Any]] = []
    exercises: list[str] = []
    extra: list[str] = []
    for path in found:
        metrics = json.loads(path.read_text())
        overrides_file = path.parent / ".hydra" / "overrides.yaml"
        overrides = yaml.safe_load(overrides_file.read_text()) if overrides_file.is_file() else []
        row: dict[str, Any] = {
            "run": str(path.parent.relative_to(directory)) if path.parent != directory else ".",
            "overrides": " ".join(overrides or []),
            "mean_auroc": metrics.get("mean_auroc"),
        }
        for exercise, result in metrics.get("exercises", {}).items():
            row[f"auroc_{exercise}"] = result.get("auroc")
            if exercise not in exercises:
                exercises.append(exercise)
        summary = metrics.get("summary") or {}
        for key in ("rmse", "auroc"):
            for name, value in (summary.get(key) or {}).items():
                row[f"{key}_{name}"] = value
                if f"{key}_{name}" not in extra:
                    extra.append(f"{key}_{name}")
        rows.append(row)
    columns = ["run", "overrides", "mean_auroc", *(f"auroc_{e}" for e in exercises), *extra]
    rows.sort(key=lambda row: _natural(row["run"]))
    # the terminal shows a few named columns (80 columns wide) and only the overrides that
    # tell the runs apart; summary.csv holds every column and every override
    common = set.intersection(*(set(row["overrides"].split()) for row in rows)) if len(rows) > 1 else set()
    shown = ["run", "overrides", "mean_auroc", *(c for c in extra if c.startswith("rmse_"))][:6]
    # plain lines above the table: a path or an override is never folded
    print(f"{len(rows)} runs (every column of each: summary.csv)")
    print(f"under {directory}")
    if common:
        print(f"all with {' '.join(sorted(common))}")
    table = Table()
    for column in shown:
        table.add_column(column.replace("_", "\n"), justify="left" if column in ("run", "overrides") else "right",
                         overflow="fold")
    for row in rows:
        cells = dict(row, overrides=" ".join(o for o in row["overrides"].split() if o not in common))
        table.add_row(*("n/a" if cells.get(c) is None else f"{cells[c]:.3f}" if isinstance(cells[c], float) else str(cells[c]) for c in shown))
    _console().print(table)
    out = directory / "summary.csv"
    with out.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)
    from psmkit.figures import sweep_figure

    figure = sweep_figure(rows, directory / "summary.png")
    print(f"wrote {out} and {figure}")
    return 0


def _natural(name: str) -> list[Any]:
    """Sort key putting run 2 before run 10."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


PLAIN_COMMANDS: dict[str, Callable[[list[str]], int]] = {"plugins": _plugins, "summarize": _summarize}


def _show_warning(message: Warning | str, category: type[Warning], *_: Any, **__: Any) -> None:
    """One line per warning: a user of the command line has no use for psmkit's source line."""
    print(f"warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``psmkit`` command line; return the exit code.

    ``argv`` defaults to ``sys.argv[1:]``; its first item is the subcommand.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    if not arguments or arguments[0] in ("-h", "--help", "help"):
        print("usage:" + USAGE + "\n\nRun `psmkit COMMAND --help` for a command's options.")
        return 0 if arguments else 2
    if arguments[0] == "--version":
        from psmkit import __version__

        print(f"psmkit {__version__}")
        return 0
    command, rest = arguments[0], arguments[1:]
    warnings.showwarning = _show_warning
    if command in PLAIN_COMMANDS:
        try:
            return PLAIN_COMMANDS[command](rest)
        except SystemExit as stop:  # argparse
            return stop.code if isinstance(stop.code, int) else 1
    if command in HYDRA_COMMANDS:
        return _run_hydra(command, rest)
    known = ", ".join([*HYDRA_COMMANDS, *PLAIN_COMMANDS])
    print(f"psmkit: unknown command {command!r}; commands are {known}", file=sys.stderr)
    return 2


if __name__ == "__main__":  # python -m psmkit.cli
    sys.exit(main())

