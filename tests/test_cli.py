"""The psmkit command line, in process and as the installed console script."""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fixtures import TOY_CONF, install_distribution

from psmkit.cli import main
from psmkit.registry import AUTOLOAD_ENV, BLOCK_ENV, KINDS

TOY = [f"hydra.searchpath=[file://{TOY_CONF.as_posix()}]", "model=toy_mean", "dataset=toy", "evaluator=toy_distance"]


@pytest.fixture(autouse=True)
def environment(monkeypatch):
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(BLOCK_ENV, raising=False)
    monkeypatch.setenv("COLUMNS", "200")


@pytest.fixture
def site(tmp_path, monkeypatch):
    """The toy plugin distribution installed on sys.path."""
    directory = install_distribution("psmkit_toy", tmp_path / "site")
    monkeypatch.syspath_prepend(str(directory))
    return directory


def run_dir(tmp_path: Path, name: str) -> tuple[Path, str]:
    path = tmp_path / name
    return path, f"hydra.run.dir={path.as_posix()}"


def test_usage_and_unknown_commands(capsys):
    assert main([]) == 2
    assert "psmkit train" in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert main(["frobnicate"]) == 2
    assert "unknown command 'frobnicate'; commands are train, evaluate, reproduce, replay, run, plugins, summarize" in capsys.readouterr().err


def test_plugins_lists_every_kind_with_distribution_and_failures(site, capsys):
    install_distribution("psmkit_broken", site)
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    for kind in KINDS:
        assert f" {kind} " in out
    assert "toy_mean" in out and "psmkit-toy 0.2.0" in out and "entry point toy" in out
    assert "psm " in out and "built-in" in out
    assert "failed to load (1)" in out and "psmkit-broken" in out and "RuntimeError: psmkit_broken_plugin is broken on purpose" in out
    assert main(["plugins", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    toy = [p for p in document["plugins"] if p["distribution"] == "psmkit-toy"]
    assert sorted((p["kind"], p["name"]) for p in toy) == [("dataset", "toy"), ("evaluator", "toy_distance"), ("model", "toy_mean")]
    assert {p["version"] for p in toy} == {"0.2.0"}
    assert toy[0]["class"].startswith("psmkit_toy_plugin.")
    assert document["failures"] == [
        {"plugin": "broken", "distribution": "psmkit-broken", "version": "0.0.1", "error": "RuntimeError: psmkit_broken_plugin is broken on purpose"}
    ]


def test_console_script_is_installed(site):
    script = Path(sys.executable).with_name("psmkit")
    assert script.is_file(), f"no psmkit console script beside {sys.executable}: install with pip install -e '.[test]'"
    environment = {**os.environ, "PYTHONPATH": str(site), BLOCK_ENV: ""}
    result = subprocess.run([str(script), "plugins", "--json"], capture_output=True, text=True, env=environment, timeout=120)
    assert result.returncode == 0, result.stderr
    names = {(p["kind"], p["name"]) for p in json.loads(result.stdout)["plugins"]}
    assert {("model", "psm"), ("model", "toy_mean"), ("dataset", "synthetic")} <= names


def test_train_evaluate_reproduce_with_a_plugin_from_an_entry_point(site, tmp_path, capsys):
    train_dir, train_run = run_dir(tmp_path, "train")
    assert main(["train", *TOY, train_run]) == 0
    out = capsys.readouterr().out
    model_dir = train_dir / "model"
    assert (model_dir / "model.json").is_file() and (model_dir / "arrays.npz").is_file()
    assert f"model saved to {model_dir}" in out
    assert re.search(r"training demonstrations\s*│\s*3\s*│", out)
    saved = json.loads((model_dir / "model.json").read_text())
    assert saved["components"]["model"]["distribution"] == "psmkit-toy"
    assert saved["config"]["dataset"] == {"name": "toy", "exercise": "reach", "n_per_label": 3, "seed": 0}
    assert (train_dir / ".hydra" / "config.yaml").is_file() and (train_dir / "train.log").is_file()

    eval_dir, eval_run = run_dir(tmp_path, "evaluate")
    assert main(["evaluate", TOY[0], "dataset=toy", f"model_path={model_dir}", eval_run]) == 0
    out = capsys.readouterr().out
    assert "AUROC correct vs erroneous: 1.000" in out
    assert "stopped 0.4" in out  # the top feedback of an erroneous reach
    with (eval_dir / "evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["label"] for r in rows] == ["therapist"] * 3 + ["correct"] * 3 + ["erroneous"] * 3
    assert {"demonstration", "label", "penalty", "top_feedback", "penalty_position", "penalty_range"} <= set(rows[0])
    assert max(float(r["penalty"]) for r in rows[:6]) < 0.02 < min(float(r["penalty"]) for r in rows[6:])
    assert len(json.loads((eval_dir / "evaluations.json").read_text())) == 9

    rep_dir, rep_run = run_dir(tmp_path, "reproduce")
    assert main(["reproduce", TOY[0], "dataset=toy", f"model_path={model_dir}", "demo_index=4", rep_run]) == 0
    out = capsys.readouterr().out
    assert "reproduced 'reach_correct_1'" in out and "duration 1.500 s (demonstration 1.500 s)" in out
    table = np.loadtxt(rep_dir / "trajectory.csv", delimiter=",", skiprows=1)
    header = (rep_dir / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t", "q_shoulder_flexion", "q_elbow_flexion"] and len(header) == 7
    assert table.shape == (50, 7) and table[-1, 0] == pytest.approx(1.5)


def test_evaluate_with_another_evaluator_refits_it(site, tmp_path, capsys):
    train_dir, train_run = run_dir(tmp_path, "train")
    assert main(["train", *TOY, train_run]) == 0
    _, eval_run = run_dir(tmp_path, "evaluate")
    capsys.readouterr()
    # the override names the evaluator group: it is fitted afresh on the therapist demonstrations
    assert main(["evaluate", *TOY, f"model_path={train_dir / 'model'}", "dataset.exercise=wave", eval_run]) == 0
    assert "AUROC correct vs erroneous: 1.000" in capsys.readouterr().out


def test_run_writes_metrics_report_and_models(site, tmp_path, capsys):
    out_dir, run = run_dir(tmp_path, "run")
    assert main(["run", *TOY, "experiment.exercises=[reach,wave]", run]) == 0
    out = capsys.readouterr().out
    assert "mean AUROC 1.000" in out and f"report: {out_dir / 'report.md'}" in out
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert sorted(metrics["exercises"]) == ["reach", "wave"]
    for result in metrics["exercises"].values():
        assert result["auroc"] == 1.0
        # experiment 2 grades the correct and erroneous sets; the therapist's demonstrations train
        assert result["n_demonstrations"] == {"correct": 3, "erroneous": 3}
        assert result["mean_penalty"]["erroneous"] > 10 * result["mean_penalty"]["correct"]
        assert set(result["timings_s"]) == {"load", "train", "evaluate", "evaluate_per_demonstration"}
    assert metrics["mean_auroc"] == 1.0
    assert metrics["components"]["model"]["name"] == "toy_mean" and "learner" not in metrics["components"]
    report = (out_dir / "report.md").read_text()
    assert "| reach | toy_distance | 1.000 |" in report and "stopped" in report
    assert "## Experiment 1: reproduction" in report and "## Experiment 2: evaluation" in report
    assert metrics["reproduction"]["reach"]["models"]["toy_mean"]["rmse"] is not None
    assert (out_dir / "penalties.png").is_file()
    assert (out_dir / "models" / "wave" / "model.json").is_file()
    assert len((out_dir / "evaluations.csv").read_text().splitlines()) == 1 + 12


def test_multirun_sweep_and_summarize(site, tmp_path, capsys):
    sweep = tmp_path / "sweep"
    arguments = ["run", "-m", *TOY, "experiment.exercises=[reach]", "dataset.seed=0,1", f"hydra.sweep.dir={sweep.as_posix()}"]
    assert main(arguments) == 0
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir()) == ["0", "1"]
    assert json.loads((sweep / "1" / "metrics.json").read_text())["components"]["dataset"]["seed"] == 1
    capsys.readouterr()
    assert main(["summarize", str(sweep)]) == 0
    out = capsys.readouterr().out
    assert "2 runs" in out and "dataset.seed=1" in out and "experiment.exercises=[reach]" in out
    with (sweep / "summary.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["run"] for r in rows] == ["0", "1"] and [float(r["mean_auroc"]) for r in rows] == [1.0, 1.0]
    assert main(["summarize", str(tmp_path / "nothing")]) == 1
    assert "no metrics.json under" in capsys.readouterr().err


def test_cfg_job_prints_the_composed_config_and_runs_nothing(tmp_path, capsys):
    out_dir, run = run_dir(tmp_path, "cfg")
    assert main(["train", "--cfg", "job", "objectives=paper", run]) == 0
    out = capsys.readouterr().out
    assert "name: psm" in out and "desired: zero" in out and "n_cut_points: 6" in out
    assert not (out_dir / "model").exists()


def test_usage_errors_are_short_and_fail(site, tmp_path, capsys):
    _, run = run_dir(tmp_path, "errors")
    assert main(["evaluate", *TOY, run]) == 1
    assert "pass model_path=<directory of a saved model>" in capsys.readouterr().err
    assert main(["train", *TOY, "model.name=nope", run]) == 1
    assert "PluginNotFoundError: no model named 'nope'; known: " in capsys.readouterr().err
    assert main(["train", *TOY, "+model._target_=os.system", run]) == 1
    assert "model._target_ = 'os.system': a config may not name a Python callable" in capsys.readouterr().err
    assert main(["reproduce", *TOY, f"model_path={tmp_path}", run]) == 1
    assert "is not a saved psmkit model" in capsys.readouterr().err


# ------------------------------------------------------------------ with the built-in plugins


def test_builtin_baselines_end_to_end(tmp_path, capsys):
    train_dir, train_run = run_dir(tmp_path, "train")
    data = "dataset.exercise=scaption"
    assert main(["train", "model=dmp", "evaluator=dtw", data, "dataset.people=0", train_run]) == 0
    assert "model saved to" in capsys.readouterr().out
    model = f"model_path={train_dir / 'model'}"
    eval_dir, eval_run = run_dir(tmp_path, "evaluate")
    assert main(["evaluate", model, data, "dataset.people=0", eval_run]) == 0
    score = float(re.search(r"AUROC correct vs erroneous: (\d\.\d+)", capsys.readouterr().out).group(1))
    assert score > 0.75  # DTW to the nearest therapist demonstration separates the synthetic errors
    with (eval_dir / "evaluations.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 16 and {r["label"] for r in rows} == {"therapist", "correct", "erroneous"}
    rep_dir, rep_run = run_dir(tmp_path, "reproduce")
    assert main(["reproduce", model, data, "demo_index=3", "constraints=phase_velocity_limit", rep_run]) == 0
    out = capsys.readouterr().out
    assert "constraints: phase_velocity_limit" in out
    duration = float(re.search(r"duration (\d+\.\d+) s", out).group(1))
    table = np.loadtxt(rep_dir / "trajectory.csv", delimiter=",", skiprows=1)
    assert table[-1, 0] - table[0, 0] == pytest.approx(duration, abs=1e-3)


def test_main_job_on_the_quick_preset_writes_every_table_and_figure(tmp_path, capsys):
    # The main job end to end on the quick preset: both experiments, every model and evaluator.
    out_dir, run = run_dir(tmp_path, "run")
    assert main(["run", "experiment=quick", run]) == 0
    out = capsys.readouterr().out
    assert f"report: {out_dir / 'report.md'}" in out
    assert "reproduction: means over exercises" in out and "grading: AUROC, means over exercises" in out
    metrics = json.loads((out_dir / "metrics.json").read_text())
    [(exercise, result)] = metrics["exercises"].items()
    assert exercise == "lateral_raise"
    assert result["n_demonstrations"] == {"correct": 49, "erroneous": 42}
    assert 0.5 < result["auroc"] <= 1.0
    assert metrics["components"]["model"]["name"] == "psm"
    learner = metrics["components"]["learner"]
    assert learner["name"] == "trajectory_matching" and learner["contexts"] == "reproduction"
    assert len(metrics["components"]["objectives"]) == 5
    reproduction = metrics["reproduction"]["lateral_raise"]
    assert set(reproduction["models"]) == {"psm", "dmp", "gmm"}
    for model, entry in reproduction["models"].items():
        assert entry["n_failed"] == 0, (model, entry["failures"])
        for key in ("rmse", "dtw", "duration"):
            assert np.isfinite(entry[key]) and entry[key] > 0, (model, key)
        assert entry["rmse"] < 0.2, model
    limited = reproduction["constrained"]["velocity_limit"]["psm"]
    assert limited["peak_phase_speed"] <= np.sqrt(2) + 1e-2
    assert limited["duration"] > reproduction["models"]["psm"]["duration"]
    fractions = reproduction["constrained"]["robot_limits"]["psm"]["peak_to_limit"]
    assert set(fractions) == {"shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion"}
    assert max(v for row in fractions.values() for v in row.values()) <= 1.01
    evaluation = metrics["evaluation"]["lateral_raise"]
    assert set(evaluation) == {"psm_penalty", "dtw", "gmm_likelihood"}
    assert evaluation["psm_penalty"]["auroc"] >= 0.95  # 0.991 measured
    # the built-in set names several people: the grading protocols are reported per evaluator
    protocols = evaluation["psm_penalty"]["protocols"]
    assert protocols["within"]["mean"] >= 0.98 and protocols["cross"]["mean"] >= 0.90 and protocols["cohort"]["mean"] >= 0.95
    assert set(protocols["cross"]["by_person"]) == {"therapist", *(f"person_{k:02d}" for k in range(1, 7))}
    for name in ("dtw", "gmm_likelihood"):
        assert evaluation[name]["protocols"]["cross"]["mean"] < protocols["cross"]["mean"], name
    assert set(metrics["summary"]["auroc_cross"]) == {"psm_penalty", "dtw", "gmm_likelihood"}
    for name, entry in evaluation.items():
        assert 0.5 < entry["auroc"] <= 1.0, name
        assert np.isfinite(entry["spread_correct"])
        for label in ("correct", "erroneous"):
            assert all(np.isfinite(v) for v in entry["log_penalty"][label].values())
    assert set(metrics["summary"]["rmse"]) == {"psm", "dmp", "gmm"}
    assert metrics["components"]["evaluator"]["name"] == "psm_penalty"
    for name in ("reproduction_lateral_raise.png", "feedback_lateral_raise.png", "penalties.png", "report.md", "evaluations.csv"):
        assert (out_dir / name).stat().st_size > 1000, name
    report = (out_dir / "report.md").read_text()
    assert "![reproduction/lateral_raise](reproduction_lateral_raise.png)" in report
    assert "| lateral_raise | velocity_limit | psm |" in report
    assert (out_dir / "models" / "lateral_raise" / "model.json").is_file()


def test_reproduce_under_robot_limits_prints_the_peak_to_limit_table(tmp_path, capsys):
    import psmkit

    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise")
    model_dir = psmkit.train(demos, evaluator=None).save(tmp_path / "model")
    _, run = run_dir(tmp_path, "reproduce")
    arguments = ["reproduce", f"model_path={model_dir}", "demo_index=5", "constraints=robot_limits", "robot=arm4", run]
    assert main(arguments) == 0
    out = capsys.readouterr().out
    assert "robot 'arm4': peak as a fraction of the limit (peak/limit), verified on the rolled-out motion" in out
    rows = [line for line in out.splitlines() if line.startswith(("shoulder_", "elbow_"))]
    assert [r.split()[0] for r in rows] == ["shoulder_abduction", "shoulder_flexion", "shoulder_int_rotation", "elbow_flexion"]
    fractions = [float(cell) for row in rows for cell in re.findall(r"(\d+\.\d+) \(", row)]
    assert len(fractions) == 16 and max(fractions) <= 1.01
