"""Issue 16, items 6 and 9: recordings cut short, marker glitches, and calls with bad values.

Also the reproductions of items 2 and 3, which belong to the model and
evaluator plugins: they are marked ``xfail(strict=True)`` so that they flip
(and must be unmarked) once those plugins are fixed.
"""

from __future__ import annotations

import numpy as np
import pytest
from fixtures import minimum_jerk_demo
from test_dataset_uiprmd import episode_path, lateral_raise, recording, write_positions

import psmkit
from psmkit.errors import ConfigError, CropError, PoseError
from psmkit_plugins.dataset_uiprmd import UiprmdDataset


@pytest.fixture(scope="module")
def trained():
    return psmkit.train([minimum_jerk_demo(seed) for seed in range(3)])


# ---------------------------------------------------------------- item 6: recordings cut short


def test_a_recording_cut_at_a_row_boundary_mid_rise_is_dropped(tmp_path):
    q = lateral_raise()
    markers = recording(q)
    write_positions(episode_path(tmp_path, "m07", 1, 1), markers)
    cut = int(0.35 * q.shape[0])  # before the top: peak 119 deg instead of 136.5
    write_positions(episode_path(tmp_path, "m07", 1, 2), {r: v[:cut] for r, v in markers.items()})
    dataset = UiprmdDataset(root=str(tmp_path), include="correct")
    assert [d.name for d in dataset.load()] == ["m07_s01_e01"]
    (item,) = dataset.dropped
    assert item.name == "m07_s01_e02"
    assert item.reason.startswith("the recording ends while still rising: the main motion is highest on its last sample")
    assert "was cut off before the top" in item.reason
    with pytest.raises(CropError, match="m07_s01_e02: the recording ends while still rising"):
        UiprmdDataset(root=str(tmp_path), include="correct", strict=True).load()


def test_a_recording_that_ends_at_a_still_top_is_kept(tmp_path):
    q = lateral_raise()
    markers = recording(q)
    stop = 50 + 100 + 10  # onset + rise + part of the hold
    write_positions(episode_path(tmp_path, "m07", 1, 1), {r: v[:stop] for r, v in markers.items()})
    (demo,) = UiprmdDataset(root=str(tmp_path)).load()
    assert np.rad2deg(demo.q[:, 0].max()) == pytest.approx(np.rad2deg(2.2), abs=1.5)


def test_a_one_frame_marker_spike_does_not_end_the_crop(tmp_path):
    q = lateral_raise()
    clean = recording(q)
    spiked = {role: values.copy() for role, values in clean.items()}
    spiked["RELB"][100] += np.array([0.0, -600.0, 800.0])  # the elbow marker glitches for one frame
    write_positions(episode_path(tmp_path, "m07", 1, 1), clean)
    write_positions(episode_path(tmp_path, "m07", 1, 2), spiked)
    demos = {d.name: d for d in UiprmdDataset(root=str(tmp_path)).load()}
    reference, glitched = demos["m07_s01_e01"], demos["m07_s01_e02"]
    # before the fix the crop stopped at 98.7 deg, frames 67-102
    assert (glitched.metadata["crop_start"], glitched.metadata["crop_stop"]) == (
        reference.metadata["crop_start"],
        reference.metadata["crop_stop"],
    )
    assert np.rad2deg(glitched.q[:, 0].max()) == pytest.approx(np.rad2deg(reference.q[:, 0].max()), abs=0.5)
    steps = {step["step"]: step for step in glitched.metadata["preprocessing"]}
    assert steps["despike"]["frames"] == {"RELB": [100]}
    assert "despike" not in {step["step"] for step in reference.metadata["preprocessing"]}


# ---------------------------------------------------------------- item 9: calls with bad values


@pytest.mark.parametrize("model", ["psm", "dmp", "gmm"])
def test_a_goal_100_rad_away_is_refused_before_any_model_runs(model):
    demos = [minimum_jerk_demo(seed) for seed in range(3)]
    trained = psmkit.train(demos, {"name": model}, evaluator=None)
    far = demos[0].q[-1] + 100.0
    with pytest.raises(PoseError, match=r"goal: shoulder_abduction = 101\.\d+ rad, beyond the bound \|q\| <= 6\.283 rad"):
        psmkit.reproduce(trained, demos[0].q[0], far)


def test_poses_must_be_finite_vectors_of_the_model_joints(trained):
    start = minimum_jerk_demo(0).q[0]
    with pytest.raises(PoseError, match=r"goal has shape \(2,\); the model has 4 joints"):
        psmkit.reproduce(trained, start, start[:2])
    with pytest.raises(PoseError, match="start holds NaN or infinite values"):
        psmkit.reproduce(trained, start * np.nan)
    with pytest.raises(PoseError, match="start_velocity has shape"):
        psmkit.reproduce(trained, start, start, start_velocity=[0.0])


@pytest.mark.parametrize(
    "constraint, match",
    [
        ({"name": "phase_velocity_limit", "v_max": "fast"}, r"constraint 'phase_velocity_limit': option 'v_max' must be a number, got 'fast'"),
        ({"name": "phase_velocity_limit", "vmax": 1.0}, r"constraint 'phase_velocity_limit' has no option\(s\) \['vmax'\]; its options are \['v_max'\]"),
        ({"name": "robot_limits", "torque": "yes"}, r"constraint 'robot_limits': option 'torque' must be true or false"),
    ],
)
def test_bad_constraint_options_are_config_errors(trained, constraint, match):
    demo = minimum_jerk_demo(0)
    with pytest.raises(ConfigError, match=match):
        psmkit.reproduce(trained, demo.q[0], demo.q[-1], constraints=[constraint])


def test_bad_options_on_the_command_line_are_short_errors(tmp_path, capsys):
    from psmkit.cli import main

    code = main(["train", "model=dmp", "evaluator=dtw", "model.n_basis=many", f"hydra.run.dir={tmp_path.as_posix()}"])
    assert code == 1
    err = " ".join(capsys.readouterr().err.split())  # the console wraps long lines
    assert "psmkit train: ConfigError: model 'dmp': option 'n_basis' must be an integer, got 'many'" in err
    assert "Traceback" not in err


def test_dtw_grades_single_joint_demonstrations():
    demos = [minimum_jerk_demo(seed) for seed in range(4)]
    one = [d.with_(q=d.q[:, :1], joint_names=d.joint_names[:1]) for d in demos]
    evaluator = psmkit.train(one[:3], {"name": "dmp"}, evaluator="dtw").evaluator
    scores = evaluator.score_many(one)
    assert [s.penalty == pytest.approx(0.0) for s in scores[:3]] == [True] * 3
    assert scores[3].penalty > 0 and set(scores[3].curves) == {"total", "shoulder_abduction"}
    np.testing.assert_allclose(scores[3].curves["total"].values, scores[3].curves["shoulder_abduction"].values)


# ---------------------------------------------------------------- items 2 and 3


#: Learners that weigh bases by how much repetitions differ, and so refuse copies of one recording.
BY_SPREAD = ("consistency", "trajectory_matching")


@pytest.mark.parametrize(
    "learner",
    ["consistency", "uniform", "reference", "cutting_plane", "trajectory_matching",
     {"name": "trajectory_matching", "scale": "expert_mean"}],
    ids=["consistency", "uniform", "reference", "cutting_plane", "trajectory_matching", "trajectory_matching-expert_mean"],
)
def test_identical_training_demonstrations_give_finite_weights_or_a_psmkit_error(learner):
    demo = minimum_jerk_demo(0)
    copies = [demo.with_(name=f"copy_{i}") for i in range(3)]
    try:
        trained = psmkit.train(copies, learner=learner)
    except psmkit.PsmkitError as error:
        assert learner in BY_SPREAD and "do not differ from each other" in str(error)
        return
    assert learner not in BY_SPREAD
    assert np.all(np.isfinite(trained.weights.weights)) and np.all(trained.weights.weights >= 0)
    assert np.isfinite(psmkit.evaluate(trained, [demo.with_(label="correct")])[0].penalty)


def test_the_default_evaluator_refuses_other_joint_names(trained):
    probe = minimum_jerk_demo(7, label="correct")
    renamed = probe.with_(joint_names=("a", "b", "c", "d"))
    with pytest.raises(psmkit.PsmkitError, match="joint"):
        psmkit.evaluate(trained, [renamed])
