"""A newcomer's first hour: what the README and docs promise, through the real entry point.

Layout checks run at 80 columns, the width of a default terminal.
"""

from __future__ import annotations

import json
import logging
import re
import warnings
from pathlib import Path

import pytest
from fixtures import TOY_CONF, install_distribution

import psmkit
from psmkit.cli import main
from psmkit.registry import AUTOLOAD_ENV, BLOCK_ENV

ROOT = Path(__file__).resolve().parents[1]
TOY = [f"hydra.searchpath=[file://{TOY_CONF.as_posix()}]", "model=toy_mean", "dataset=toy", "evaluator=toy_distance"]


@pytest.fixture(autouse=True)
def narrow_terminal(monkeypatch):
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(BLOCK_ENV, raising=False)
    monkeypatch.setenv("COLUMNS", "80")


@pytest.fixture
def site(tmp_path, monkeypatch):
    directory = install_distribution("psmkit_toy", tmp_path / "site")
    monkeypatch.syspath_prepend(str(directory))
    return directory


def lines_of(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.strip()]


# ------------------------------------------------------------------ the pages stand alone


def user_pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


@pytest.mark.parametrize("page", user_pages(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_no_page_names_a_file_outside_the_repository(page):
    text = page.read_text()
    assert "DESIGN" not in text and "../shared" not in text and "STYLE.md" not in text
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if re.match(r"[a-z]+://|mailto:", target):
            continue
        resolved = (page.parent / target).resolve()
        assert resolved.is_relative_to(ROOT), f"{page.name} links outside the repository: {target}"
        assert resolved.exists(), f"{page.name} links to a missing file: {target}"


def test_no_loader_metadata_cites_a_design_document():
    for source in (ROOT / "plugins").rglob("*.py"):
        assert "DESIGN" not in source.read_text(), source


# ------------------------------------------------------------------ help and errors


def test_top_level_help_lists_every_option_of_the_commands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "psmkit plugins [--json] [-v]" in out and "psmkit plugins --check" in out


def test_each_command_has_its_own_help(capsys):
    helps = {}
    for command in ("train", "evaluate", "reproduce", "replay", "run"):
        assert main([command, "--help"]) == 0
        helps[command] = capsys.readouterr().out
        assert helps[command].startswith(f"psmkit {command}: ")
        assert "== Configuration groups ==" in helps[command]  # Hydra's list follows
    assert "report.html" in helps["run"] and "model_path=DIR" in helps["evaluate"]
    assert len({text.split("== Configuration groups ==")[0] for text in helps.values()}) == 5


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("evaluator=null", "evaluator=null: a config group takes the name of one of its options, not null; "
                           "to go without it, remove the group with '~evaluator'"),
        ("+model.n_cut=5", "model 'toy_mean' has no option(s) ['n_cut']"),
    ],
)
def test_a_wrong_override_is_one_line_not_a_traceback(site, tmp_path, capsys, override, expected):
    assert main(["train", *TOY, override, f"hydra.run.dir={tmp_path.as_posix()}"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert expected in " ".join(err.split())


def test_run_experiment_takes_a_string_directory(site, tmp_path):
    from psmkit.registry import load_registry

    registry = load_registry()
    config = {
        "model": {"name": "toy_mean"},
        "evaluator": {"name": "toy_distance"},
        "dataset": {"name": "toy", "exercise": "reach", "n_per_label": 3, "seed": 0},
        "experiment": {"exercises": ["reach"], "reproduction": None, "figures": False},
    }
    metrics = psmkit.run_experiment(config, str(tmp_path / "run"), registry=registry)
    assert (tmp_path / "run" / "metrics.json").is_file() and "exercises" in metrics


# ------------------------------------------------------------------ silent defaults and noise


def test_evaluate_grades_the_dataset_the_model_was_trained_on(tmp_path, capsys):
    train_dir = tmp_path / "train"
    assert main(["train", "model=dmp", "evaluator=dtw", "dataset.exercise=scaption", "dataset.people=0",
                 f"hydra.run.dir={train_dir.as_posix()}"]) == 0
    capsys.readouterr()
    eval_dir = tmp_path / "evaluate"
    assert main(["evaluate", f"model_path={train_dir / 'model'}", f"hydra.run.dir={eval_dir.as_posix()}"]) == 0
    out = capsys.readouterr().out
    assert "using the dataset settings recorded with the model (exercise='scaption', people=0)" in " ".join(out.split())
    rows = json.loads((eval_dir / "evaluations.json").read_text())
    assert rows and all("scaption" in row["name"] for row in rows)
    # a key the user sets wins; the recorded ones fill the rest
    again = tmp_path / "again"
    assert main(["evaluate", f"model_path={train_dir / 'model'}", "dataset.people=1",
                 f"hydra.run.dir={again.as_posix()}"]) == 0
    rows = json.loads((again / "evaluations.json").read_text())
    assert all("scaption" in row["name"] for row in rows) and len(rows) > 16


def test_each_dropped_item_is_reported_once(tmp_path, caplog):
    from psmkit_plugins.dataset_files import FilesDataset

    options = FilesDataset.example(tmp_path)
    (tmp_path / "correct" / "broken.csv").write_text("t,shoulder_abduction\n0,nan\n")
    with caplog.at_level(logging.INFO, logger="psmkit"), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        demos = psmkit.load_dataset("files", **options)
    logged = [r.getMessage() for r in caplog.records if "broken.csv" in r.getMessage()]
    assert len(logged) == 1 and logged[0].startswith("dataset files dropped")
    [warning] = [w for w in caught if "dropped" in str(w.message)]
    assert str(warning.message) == (
        f"dataset 'files' dropped 1 item(s), kept {len(demos)}; each reason is logged (by a command, to the "
        "log file in its run directory) and listed in DemonstrationSet.dropped"
    )
    assert "broken.csv" not in str(warning.message)


def test_the_command_line_prints_a_warning_in_one_line(tmp_path, capfd):
    from psmkit_plugins.dataset_files import FilesDataset

    data = tmp_path / "data"
    FilesDataset.example(data)
    (data / "correct" / "broken.csv").write_text("t,shoulder_abduction\n0,nan\n")
    run = tmp_path / "run"
    assert main(["train", "model=dmp", "evaluator=dtw", "dataset=files", f"dataset.path={data.as_posix()}",
                 "dataset.signals=[trunk_tilt]", f"hydra.run.dir={run.as_posix()}"]) == 0
    err = capfd.readouterr().err
    assert [line for line in err.splitlines() if line.strip()] == [
        "warning: dataset 'files' dropped 1 item(s), kept 7; each reason is logged (by a command, to the log "
        "file in its run directory) and listed in DemonstrationSet.dropped"
    ]
    [log] = run.glob("*.log")
    assert "dataset files dropped correct/broken: broken.csv" in log.read_text()


# ------------------------------------------------------------------ 80 columns


def test_paths_and_hints_are_never_wrapped(site, tmp_path, capsys):
    deep = tmp_path / ("a_rather_long_directory_name_" * 3) / "train"
    assert main(["train", *TOY, f"hydra.run.dir={deep.as_posix()}"]) == 0
    out = capsys.readouterr().out
    [hint] = [line for line in out.splitlines() if line.startswith("grade with it:")]
    assert hint == f"grade with it:  psmkit evaluate model_path={deep / 'model'}"
    [saved] = [line for line in out.splitlines() if line.startswith("model saved to")]
    assert saved.endswith(str(deep / "model"))
    # the hint runs as printed: the model's recorded dataset needs no overrides
    command = hint.split("psmkit ", 1)[1].split()
    assert main([*command, f"hydra.run.dir={(tmp_path / 'graded').as_posix()}"]) == 0
    assert "AUROC correct vs erroneous" in capsys.readouterr().out


def test_summarize_fits_80_columns_in_run_order(site, tmp_path, capsys):
    sweep = tmp_path / "sweep"
    seeds = ",".join(str(seed) for seed in range(12))
    arguments = ["run", "-m", *TOY, "experiment.exercises=[reach]", f"dataset.seed={seeds}",
                 f"hydra.sweep.dir={sweep.as_posix()}"]
    assert main(arguments) == 0
    capsys.readouterr()
    assert main(["summarize", str(sweep)]) == 0
    out = capsys.readouterr().out
    assert all(len(line) <= 80 for line in out.splitlines() if not line.startswith(("wrote ", "under ", "all with "))), out
    runs = [m.group(1) for m in re.finditer(r"^│ (\d+) ", out, re.MULTILINE)]
    assert runs == [str(n) for n in range(12)]
    assert "dataset.seed=11" in out and "all with dataset=toy" in out  # the shared overrides once, above
    assert "mean" in out and "auroc" in out


def test_the_main_job_lists_what_it_left_out(tmp_path):
    from psmkit_plugins.dataset_files import FilesDataset

    options = FilesDataset.example(tmp_path / "data")
    (tmp_path / "data" / "correct" / "broken.csv").write_text("t,shoulder_abduction\n0,nan\n")
    config = {
        "model": {"name": "dmp"},
        "evaluator": {"name": "dtw"},
        "dataset": {"name": "files", **options},
        "experiment": {"reproduction": None, "figures": False, "evaluation": {"baselines": []}},
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the drop's warning; the report must hold it
        metrics = psmkit.run_experiment(config, tmp_path / "run")
    [entry] = metrics["left_out"]
    assert entry["stage"] == "dataset" and entry["item"] == "correct/broken" and "broken.csv" in entry["reason"]
    assert entry["exercise"] == "(any)"  # a file the loader could not read names no exercise
    report = (tmp_path / "run" / "report.md").read_text()
    assert "## Left out, and why (1)" in report and "`correct/broken`" in report
    assert "correct/broken" in (tmp_path / "run" / "report.html").read_text()
