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


def test_settled_end_trims_only_the_rest_at_the_goal():
    from psmkit.metrics import rmse_normalised, settled_end

    t = np.linspace(0.0, 2.0, 201)
    s = np.clip(t, 0.0, 1.0)
    moving = np.column_stack([10 * s**3 - 15 * s**4 + 6 * s**5, 0.5 * s])  # arrives at t = 1 s, then rests
    end = settled_end(moving)
    assert 85 <= end <= 101  # within 1% of the range of the goal shortly before t = 1 s
    # the same motion with and without a second of rest at the goal compares as equal
    assert rmse_normalised(t, moving, t[:101], moving[:101]) < 2e-3
