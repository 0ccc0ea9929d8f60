"""The main job on real people: ``psmkit run dataset=uiprmd`` on a few UI-PRMD recordings.

The fixture (tests/fixtures/uiprmd_real, see its README) holds two subjects'
recordings of two shoulder movements, unmodified: real noise, real styles.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from psmkit.cli import main

FIXTURE = Path(__file__).parent / "fixtures" / "uiprmd_real"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    directory = tmp_path_factory.mktemp("uiprmd_run")
    code = main(["run", "dataset=uiprmd", f"dataset.root={FIXTURE.as_posix()}", f"hydra.run.dir={directory.as_posix()}"])
    assert code == 0
    return directory, json.loads((directory / "metrics.json").read_text())


def test_it_writes_the_report_the_page_and_the_metrics(run):
    directory, _ = run
    for name in ("report.md", "report.html", "metrics.json", "evaluations.csv"):
        assert (directory / name).stat().st_size > 0, name
    html = (directory / "report.html").read_text()
    assert "m07" in html and "m10" in html


def test_every_movement_is_graded_within_and_across_the_two_people(run):
    _, metrics = run
    assert sorted(metrics["exercises"]) == ["m07", "m10"]
    for movement, result in metrics["exercises"].items():
        protocols = result["protocols"]
        # within: train on 3 correct repetitions of a person, grade their others;
        # cross: each person in turn is the therapist of the other
        for protocol in ("within", "cross"):
            assert protocols[protocol] is not None and 0.0 <= protocols[protocol] <= 1.0, (movement, protocol)
        assert protocols["within"] >= 0.75, (movement, protocols)  # real errors are large within a person
    # the baselines are graded by the same protocols, beside the PSM
    assert {"psm_penalty", "dtw", "gmm_likelihood"} <= set(metrics["summary"]["auroc_cross"])


def test_reproduction_runs_on_the_real_recordings_with_the_baselines_beside(run):
    _, metrics = run
    for movement in ("m07", "m10"):
        models = metrics["reproduction"][movement]["models"]
        assert {"psm", "dmp", "gmm"} <= set(models)
        for name, result in models.items():
            assert result["n"] >= 1 and result["n_failed"] == 0, (movement, name, result["failures"])
            assert 0.0 < result["rmse"] < 0.5, (movement, name)


def test_everything_left_out_is_listed_with_its_reason(run):
    directory, metrics = run
    left_out = metrics["left_out"]
    assert isinstance(left_out, list)
    report = (directory / "report.md").read_text()
    html = (directory / "report.html").read_text()
    for entry in left_out:
        assert set(entry) == {"exercise", "stage", "item", "reason"} and entry["reason"]
        assert entry["item"] in report and entry["item"] in html
    if left_out:
        assert f"## Left out, and why ({len(left_out)})" in report
