"""The Python API end to end on the built-in set: names, defaults and what a saved model records."""

from __future__ import annotations

import json

import numpy as np
import pytest

import psmkit


@pytest.fixture(scope="module")
def scaption():
    return psmkit.load_dataset("synthetic", exercise="scaption")


def test_load_dataset_returns_a_list_that_remembers_its_settings(scaption):
    assert isinstance(scaption, list) and isinstance(scaption, psmkit.DemonstrationSet)
    assert scaption.settings["name"] == "synthetic" and scaption.settings["exercise"] == "scaption"
    assert scaption.dropped == []
    scaption.settings["roles"].append("changed")  # a copy: the source is not touched
    assert "changed" not in psmkit.load_dataset("synthetic", exercise="scaption").settings["roles"]


def test_a_saved_model_records_the_resolved_dataset_settings(scaption, tmp_path):
    trained = psmkit.train(scaption, evaluator=None, learner="uniform")
    assert trained.config["dataset"]["exercise"] == "scaption"
    assert trained.config["training_demonstrations"] == [d.name for d in scaption if d.label == "therapist"]
    path = trained.save(tmp_path / "model")
    saved = json.loads((path / "model.json").read_text())
    assert saved["config"]["dataset"]["seed"] == 0
    loaded = psmkit.load_model(path)
    start, goal = scaption[5].q_smooth[0], scaption[5].q_smooth[-1]
    a = psmkit.reproduce(trained, start=start, goal=goal)
    b = psmkit.reproduce(loaded, start=start, goal=goal)
    np.testing.assert_allclose(a.q, b.q, atol=1e-9)


def test_unknown_names_say_what_is_known(scaption):
    with pytest.raises(psmkit.PluginNotFoundError, match="known: .*psm"):
        psmkit.train(scaption, model="no_such_model")
    with pytest.raises(psmkit.PluginNotFoundError, match="no dataset named 'nope'"):
        psmkit.load_dataset("nope")
