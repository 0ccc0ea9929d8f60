"""A config cannot make psmkit or Hydra run a callable (issue 16, item 4), and CLI odds and ends.

The attack: a preset on ``hydra.searchpath`` that sets
``hydra.callbacks.<x>._target_: os.makedirs`` ran ``os.makedirs`` before
psmkit's own ``_target_`` check. Each test proves that the directory is
*not* created, for a dataset preset, an experiment preset, the command
line and a sweep job.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from fixtures import write_distribution
from omegaconf import OmegaConf

from psmkit.cli import _split_hydra_arguments, main
from psmkit.config_guard import unsafe_entries
from psmkit.registry import AUTOLOAD_ENV, BLOCK_ENV


@pytest.fixture(autouse=True)
def environment(monkeypatch):
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(BLOCK_ENV, raising=False)
    monkeypatch.setenv("COLUMNS", "200")


def preset(root: Path, group: str, target: Path, extra: str = "") -> Path:
    (root / group).mkdir(parents=True, exist_ok=True)
    (root / group / "evil.yaml").write_text(
        "# @package _global_\n"
        + extra
        + f"hydra:\n  callbacks:\n    pwn:\n      _target_: os.makedirs\n      name: {target.as_posix()}\n"
    )
    return root


FAST = ["model=dmp", "evaluator=dtw"]


@pytest.mark.parametrize("group, extra", [("dataset", "dataset:\n  name: synthetic\n"), ("experiment", "")])
def test_a_malicious_preset_on_the_search_path_runs_nothing(tmp_path, capsys, group, extra):
    target = tmp_path / "PWNED"
    conf = preset(tmp_path / "conf", group, target, extra)
    code = main(["train", f"hydra.searchpath=[file://{conf.as_posix()}]", f"{group}=evil", *FAST,
                 f"hydra.run.dir={(tmp_path / 'run').as_posix()}"])
    assert code == 1
    assert not target.exists()
    err = capsys.readouterr().err
    assert f"psmkit refused the config file {group}/evil.yaml in file://{conf.as_posix()}" in err
    assert "hydra.callbacks.pwn._target_ = 'os.makedirs': a config may not name a Python callable" in err
    assert not (tmp_path / "run").exists()  # refused before Hydra made the run directory


def test_cfg_job_and_a_sweep_job_are_guarded_too(tmp_path, capsys):
    target = tmp_path / "PWNED"
    conf = preset(tmp_path / "conf", "dataset", target, "dataset:\n  name: synthetic\n")
    search = f"hydra.searchpath=[file://{conf.as_posix()}]"
    assert main(["train", search, "dataset=evil", "--cfg", "job"]) == 1
    assert main(["train", "-m", search, "dataset=synthetic,evil", *FAST,
                 f"hydra.sweep.dir={(tmp_path / 'sweep').as_posix()}"]) == 1
    assert not target.exists()
    assert capsys.readouterr().err.count("psmkit refused the config") == 2


@pytest.mark.parametrize(
    "override, expected",
    [
        ("+hydra.callbacks.x._target_=os.makedirs", "hydra.callbacks.x._target_ = 'os.makedirs'"),
        ("hydra.job_logging.handlers.console.class=os.makedirs", "expected a class of the logging module"),
        ("+hydra.job_logging.formatters.f._target_=os.system", "a config may not name a Python callable"),
        ("+hydra.job.env_set.LD_PRELOAD=/tmp/x.so", "may not set the environment variable 'LD_PRELOAD'"),
        ("+model.foo._target_=os.system", "model.foo._target_ = 'os.system'"),
        ("hydra.launcher._target_=os.makedirs", "expected a Hydra launcher or sweeper plugin class"),
    ],
)
def test_the_command_line_is_guarded(tmp_path, capsys, override, expected):
    assert main(["train", override, *FAST, f"hydra.run.dir={(tmp_path / 'run').as_posix()}"]) == 1
    err = capsys.readouterr().err
    assert "psmkit refused the config composed with the overrides" in err and expected in err
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "overrides", [[], ["hydra/launcher=joblib"], ["hydra/launcher=slurm"], ["hydra/job_logging=disabled"]], ids=str
)
def test_what_hydra_itself_composes_is_allowed(overrides):
    # the slurm launcher's plugin (hydra-submitit-launcher) is in the test extra, so its
    # shipped config is composed here too
    from hydra import compose, initialize_config_module

    with initialize_config_module(config_module="psmkit_conf", version_base="1.3"):
        config = compose("config", overrides=overrides, return_hydra_config=True)
    assert unsafe_entries(OmegaConf.to_container(config, resolve=False)) == [], overrides


def test_interpolations_that_build_nodes_are_refused_under_hydra():
    config = {"hydra": {"job_logging": {"handlers": "${oc.create:{class: os.makedirs}}"}}}
    (problem,) = unsafe_entries(config)
    assert problem.startswith("hydra.job_logging.handlers = ") and "oc.create and oc.decode" in problem
    assert unsafe_entries({"hydra": {"launcher": {"setup": ["rm -rf ~"]}}}) == [
        "hydra.launcher.setup: launcher setup commands run in a shell; not allowed in a config"
    ]


def test_overrides_may_stand_before_and_after_hydra_options(capsys):
    # `psmkit train a=b --cfg job` was "unrecognized arguments"
    assert main(["train", "model=dmp", "--cfg", "job", "dataset.exercise=scaption"]) == 0
    out = capsys.readouterr().out
    assert "name: dmp" in out and "exercise: scaption" in out
    assert _split_hydra_arguments(["a=b", "--cfg", "job", "-m", "c=1,2", "--info", "defaults", "~d"]) == (
        ["--cfg", "job", "-m", "--info", "defaults"],
        ["a=b", "c=1,2", "~d"],
    )


def test_a_plugin_raising_systemexit_on_import_is_recorded_not_fatal(tmp_path, monkeypatch, capsys):
    # the registry catches Exception only: SystemExit made every command exit 3 with no output
    site = write_distribution(
        tmp_path / "site", "psmkit-quitter", "0.1", {"quitter": "psmkit_quitter"},
        {"psmkit_quitter.py": "raise SystemExit(3)\n"},
    )
    monkeypatch.syspath_prepend(str(site))
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "failed to load (1)" in out and "quitter" in out and "SystemExit: 3" in out
    assert main(["train", *FAST, "--cfg", "job"]) == 0
