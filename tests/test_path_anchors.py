"""The expert path targets anchored on a reproduction's own start and goal (``anchor_path``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import psmkit
from psmkit.metrics import rmse_normalised


@pytest.fixture(scope="module")
def lateral_raise():
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0)
    training = [d for d in demos if d.label == "therapist"]
    return demos, training


def test_the_targets_move_by_the_start_and_goal_offsets_linearly_in_phase(lateral_raise):
    _, training = lateral_raise
    model = psmkit.train(training, {"name": "psm", "anchor_path": True}, evaluator=None).model
    space = model.space
    start, goal = training[0].q_smooth[0], training[0].q_smooth[-1]
    plain = model.bind(start, np.zeros(start.size), float(space.transform.phase(goal)))
    a, b = np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.0, -0.1])
    anchored = plain.with_path_anchors(a, b)
    context = plain.context
    x = np.linspace(context.x_start, context.x_goal, 7)
    s = (x - context.x_start) / (context.x_goal - context.x_start)
    for basis in model.bases:
        moved = anchored.desired(basis, x) - plain.desired(basis, x)
        if basis.name in space._path_anchored and basis.characteristic == "position":
            np.testing.assert_allclose(moved, a[basis.dim] + (b[basis.dim] - a[basis.dim]) * s, atol=1e-12)
        elif basis.name in space._path_anchored:
            assert basis.characteristic == "direction"
            np.testing.assert_allclose(moved, (b[basis.dim] - a[basis.dim]) / (context.x_goal - context.x_start), atol=1e-12)
        else:  # timing and curvature targets do not move
            np.testing.assert_allclose(moved, 0.0, atol=1e-12)
    assert {b.characteristic for b in model.bases if b.name in space._path_anchored} == {"position", "direction"}


def test_a_start_and_goal_off_the_therapists_path_are_reached_along_the_therapists_shape(lateral_raise):
    """Another person's posture: the same movement shifted by a constant joint offset."""
    demos, training = lateral_raise
    held = next(d for d in demos if d.label == "correct")
    offset = np.array([0.0, 0.25, -0.2, 0.3])  # flexion, rotation and elbow of another build [rad]
    shifted = held.q_smooth + offset
    errors = {}
    for anchor in (False, True):
        trained = psmkit.train(training, {"name": "psm", "anchor_path": anchor}, evaluator=None)
        trajectory = psmkit.reproduce(trained, start=shifted[0], goal=shifted[-1])
        errors[anchor] = rmse_normalised(trajectory.t, trajectory.q, held.t, shifted)
    # measured: 0.082 rad without the anchors, 0.012 with them
    assert errors[True] < 0.5 * errors[False], errors


def test_a_saved_model_keeps_its_anchors_and_an_older_one_plans_as_it_did(lateral_raise, tmp_path):
    _, training = lateral_raise
    trained = psmkit.train(training, {"name": "psm", "anchor_path": True}, evaluator=None)
    trained.save(tmp_path / "model")
    loaded = psmkit.load_model(tmp_path / "model")
    assert loaded.model.options["anchor_path"] is True
    assert loaded.model.space._path_anchored == trained.model.space._path_anchored
    # a model file written before the option: no anchors, and it plans as it did
    path = tmp_path / "model" / "model.json"
    info = json.loads(path.read_text())
    meta = info["components"]["model"]["meta"]
    del meta["options"]["anchor_path"], meta["path_bases"]
    path.write_text(json.dumps(info))
    older = psmkit.load_model(tmp_path / "model")
    assert older.model.options["anchor_path"] is False and not older.model.space._path_anchored
    start, goal = training[0].q_smooth[0] + 0.1, training[0].q_smooth[-1] + 0.1
    trained.model.options["anchor_path"] = False  # the same weights and targets, planned without anchors
    np.testing.assert_allclose(older.model.plan(start, goal).p, trained.model.plan(start, goal).p, rtol=1e-9, atol=1e-9)
