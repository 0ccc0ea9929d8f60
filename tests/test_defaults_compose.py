"""Defaults that compose: each model gets an evaluator that grades it, and solvers stay quiet."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import pytest

import psmkit
from psmkit.cli import main
from psmkit.solver_output import SOLVER_OUTPUT_ENV


@pytest.fixture(scope="module")
def lateral():
    return psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0)


@pytest.mark.parametrize("model", ["dmp", "gmm"])
def test_training_a_baseline_model_as_written_works(tmp_path, capsys, model):
    assert main(["train", f"model={model}", "dataset.people=0", f"hydra.run.dir={tmp_path.as_posix()}"]) == 0
    out = capsys.readouterr().out
    assert "model saved to" in out
    trained = psmkit.load_model(tmp_path / "model")
    assert trained.model.name == model and trained.evaluator is not None
    assert trained.evaluator.supports_model(trained.model) is None


def test_an_explicit_pair_that_cannot_work_is_refused_with_the_reason(tmp_path, capsys):
    arguments = ["train", "model=dmp", "evaluator.progress=phase", "dataset.people=0", f"hydra.run.dir={tmp_path.as_posix()}"]
    assert main(arguments) == 1
    err = " ".join(capsys.readouterr().err.split())
    assert "evaluator 'psm_penalty' cannot grade model 'dmp'" in err and "characteristic space" in err


def test_the_default_evaluator_gives_way_to_the_models_own(lateral, caplog):
    # psm_penalty's default (anatomical) progress reads the arm's joints; a robot's joints are not
    renamed = [demo.with_(joint_names=("j1", "j2", "j3", "j4")) for demo in lateral]
    with caplog.at_level(logging.WARNING, logger="psmkit"):
        trained = psmkit.train(renamed, "dmp")
    assert trained.evaluator.name == "dtw" == trained.model.default_evaluator
    assert any("fitting the model's default evaluator dtw" in r.getMessage() for r in caplog.records)
    with pytest.raises(psmkit.ConfigError, match=r"cannot grade model 'dmp'.*arm joints"):
        psmkit.train(renamed, "dmp", evaluator="psm_penalty")  # chosen, so not replaced


def test_every_builtin_model_declares_an_evaluator_that_supports_it(lateral):
    registry = psmkit.load_registry()
    for name in ("psm", "dmp", "gmm"):
        model = registry.create("model", name)
        assert model.default_evaluator in registry.names("evaluator")
    trained = psmkit.train(lateral, "dmp", evaluator="dtw")
    assert trained.evaluator.supports_model(trained.model) is None


@pytest.mark.parametrize(("shown", "expected"), [("", False), ("1", True)])
def test_the_lp_solver_banner_is_hidden_unless_asked_for(shown, expected):
    script = (
        "import psmkit\n"
        "demos = psmkit.load_dataset('synthetic', exercise='lateral_raise', people=0)\n"
        "psmkit.train(demos, learner='cutting_plane', evaluator=None)\n"
    )
    environment = {**os.environ, SOLVER_OUTPUT_ENV: shown}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=environment, timeout=300)
    assert done.returncode == 0, done.stderr
    assert ("HiGHS" in done.stdout + done.stderr) is expected


def test_train_shows_where_the_reproduction_and_the_grading_weights_come_from(tmp_path, capsys):
    assert main(["train", "dataset.people=0", f"hydra.run.dir={tmp_path.as_posix()}"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "reproduction weights │ 55 bases, learner trajectory_matching" in out
    assert "grading weights │ consistency" in out and "learned by psm_penalty" in out
    trained = psmkit.load_model(tmp_path / "model")
    assert trained.weights.learner == "trajectory_matching"  # saved with the model
    assert trained.evaluator.grading_weights().startswith("consistency")
