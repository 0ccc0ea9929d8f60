"""Streaming feedback (psmkit.stream, psm_penalty's causal grader) on the built-in set."""

from __future__ import annotations

import json
import math
import warnings
from collections import defaultdict

import numpy as np
import pytest
from scipy.signal import savgol_filter

import psmkit
from psmkit.anatomy import humerothoracic
from psmkit.streaming import CausalSmoother, samples, savgol_rows
from psmkit_plugins.psm.streaming import pose_angles

#: The groups that name each error type's own characteristic.
RIGHT_GROUPS = {"reduced_range": {"range"}, "trunk_lean": {"trunk", "lean_peak"}}


def replay(trained, demo, **options):
    grader = psmkit.stream(trained, name=demo.name, label=demo.label, metadata=demo.metadata,
                           smoothing_window_s=demo.smoothing_window_s, **options)
    states = [grader.update(t, q, signals) for t, q, signals in samples(demo)]
    return grader, states


@pytest.fixture(scope="module")
def built_in():
    """Every built-in demonstration, streamed with the model of its own exercise: (demo, offline, grader, states)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demos = psmkit.load_dataset("synthetic", exercise="all")
        by_exercise = defaultdict(list)
        for demo in demos:
            by_exercise[demo.metadata.get("exercise")].append(demo)
        results = []
        for group in by_exercise.values():
            trained = psmkit.train(psmkit.training_set(group))
            offline = psmkit.evaluate(trained, group)
            for demo, evaluation in zip(group, offline):
                grader, states = replay(trained, demo)
                results.append((demo, evaluation, grader, states))
    return results


def test_pose_angles_are_the_humerothoracic_angles():
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.3, 1.3, (300, 4))
    q[:, 3] = rng.uniform(0.05, 2.6, 300)
    expected = humerothoracic(q)
    got = np.array([pose_angles(*row) for row in q])
    for i, name in enumerate(("elevation", "plane", "axial", "elbow")):
        wrapped = np.angle(np.exp(1j * (got[:, i] - expected[name])))
        assert np.max(np.abs(wrapped)) < 1e-12, name


def test_smoothing_rows_are_the_offline_filter_and_the_end_point_fit_is_exact_for_quadratics():
    y = np.random.default_rng(1).normal(size=(80, 4))
    for n in (5, 11, 31):
        start, centre, end = savgol_rows(n, 3)
        h = n // 2
        offline = savgol_filter(y, n, 3, axis=0, mode="interp")
        assert np.allclose(start @ y[:n], offline[:h], atol=1e-12)
        assert np.allclose([centre @ y[c - h : c + h + 1] for c in range(h, 80 - h)], offline[h : 80 - h], atol=1e-12)
        assert np.allclose(end @ y[-n:], offline[-h:], atol=1e-12)
    smoother = CausalSmoother(0.1)
    smoother.start(0.01)
    t = np.arange(50) * 0.01
    quadratic = 0.3 + 2.0 * t - 4.0 * t**2
    for k in (3, 20, 49):
        value, slope = smoother.apply(quadratic, k)
        assert value == pytest.approx(quadratic[k]) and slope == pytest.approx(2.0 - 8.0 * t[k])


def test_finish_is_the_offline_evaluation_of_every_built_in_demonstration(built_in):
    for demo, offline, grader, _ in built_in:
        evaluation = grader.finish()
        assert evaluation.name == offline.name and evaluation.label == offline.label
        assert math.isclose(evaluation.penalty, offline.penalty, rel_tol=1e-9, abs_tol=1e-12), demo.name
        assert evaluation.breakdown == pytest.approx(offline.breakdown, rel=1e-9, abs=1e-12), demo.name
        assert evaluation.feedback == offline.feedback, demo.name
        assert grader.finish() is evaluation


def test_the_running_total_at_the_last_sample_is_within_5_percent_of_the_offline_penalty(built_in):
    errors = {demo.name: states[-1].penalty / offline.penalty - 1.0 for demo, offline, _, states in built_in}
    worst = max(errors, key=lambda name: abs(errors[name]))
    assert abs(errors[worst]) <= 0.05, f"{worst}: {errors[worst]:+.3f} of the offline penalty"
    assert len(errors) >= 100


def test_reduced_range_and_trunk_lean_are_named_before_the_movement_ends(built_in):
    """Every reduced-range and trunk-lean execution the offline grade flags is named first, with its
    own group, before the recording ends (built-in set at 300 Hz: reduced range 25 of 28, the 3 others
    without any message offline or streamed; trunk lean 28 of 28)."""
    counts = {error: {"executions": 0, "offline": 0, "first_right": 0, "before_end": 0} for error in RIGHT_GROUPS}
    for demo, offline, grader, _ in built_in:
        error = demo.metadata.get("error")
        if demo.label != "erroneous" or error not in RIGHT_GROUPS:
            continue
        count = counts[error]
        count["executions"] += 1
        first = grader.messages[0] if grader.messages else None
        if offline.feedback:
            count["offline"] += 1
            assert first is not None and first.group in RIGHT_GROUPS[error], (
                f"{demo.name}: offline says {offline.feedback[0]!r}, the stream's first message is {first}")
        if first is not None and first.group in RIGHT_GROUPS[error]:
            count["first_right"] += 1
            count["before_end"] += first.t < demo.t[-1]
    for error, count in counts.items():
        assert count["executions"] and count["first_right"] >= count["offline"] >= 0.8 * count["executions"], (error, count)
        assert count["before_end"] == count["first_right"], (error, count)


def test_no_message_for_at_least_90_percent_of_the_correct_executions(built_in):
    correct = [grader for demo, _, grader, _ in built_in if demo.label == "correct"]
    quiet = sum(1 for grader in correct if not grader.messages)
    assert correct and quiet >= 0.9 * len(correct), f"{quiet} of {len(correct)} correct executions without a message"


def test_messages_fire_once_with_the_time_and_progress_of_their_sample(built_in):
    for demo, _, grader, states in built_in:
        fired = [m for state in states for m in state.messages]
        assert fired == grader.messages
        assert len({m.group for m in fired}) == len(fired) <= 3
        for state in states:
            for m in state.messages:
                assert (m.t, m.progress) == (state.t, state.progress)
                assert m.text and "{" not in m.text
        assert all(b.progress >= a.progress for a, b in zip(states, states[1:])), demo.name


def test_plane_drift_is_the_offline_characteristic_on_every_committed_sample(built_in):
    """The anchor (the first committed sample at 45 deg of elevation) is known causally: before it the
    drift is 0, from it the plane's change, as PlaneDrift.series offline."""
    checked = 0
    for demo, _, grader, _ in built_in[::7]:
        family = next((f for f in grader.evaluator.families if f.name == "plane_drift"), None)
        key = next((j for j, (kind, _, _) in enumerate(grader._key_kind) if kind == "drift"), None)
        if family is None or key is None:
            continue
        offline = family.series(grader.demonstration(), "plane_drift")
        committed = grader._committed
        streamed = [grader._values(c, grader._angles[c].tolist())[key] for c in range(committed)]
        assert np.allclose(streamed, offline[:committed], rtol=0, atol=1e-9), demo.name
        checked += 1
    assert checked >= 20


def test_smoothness_is_unknown_while_moving_and_the_offline_value_at_rest(built_in):
    settled = 0
    for demo, offline, _, states in built_in:
        assert all("smoothness" not in state.breakdown for state in states if state.progress < 0.1), demo.name
        if states[-1].settled:
            settled += 1
            assert states[-1].breakdown["smoothness"] == pytest.approx(offline.breakdown["smoothness"], rel=1e-9, abs=1e-12), demo.name
    assert settled >= 0.9 * len(built_in)


def test_a_family_without_a_causal_form_is_graded_at_the_end_with_its_offline_methods(monkeypatch):
    """Not unsupported: unknown while moving (left out of the running total), then the family's own
    offline grade of the recording so far; its message fires once settled, worded as offline."""
    import psmkit_plugins.psm.streaming as streaming

    monkeypatch.delitem(streaming.DISTRIBUTED_FAMILIES, "plane_drift")
    monkeypatch.delitem(streaming.SCALAR_FAMILIES, "smoothness")
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", roles=["therapist", "erroneous"], errors=["jerky", "path_drift"])
    trained = psmkit.train(demos)
    for demo in [d for d in demos if d.label == "erroneous"]:
        grader, states = replay(trained, demo)
        offline = psmkit.evaluate(trained, [demo])[0]
        assert grader.finish().penalty == offline.penalty
        early = [state for state in states if state.progress < 0.1]
        assert early and all("plane_drift" not in s.breakdown and "smoothness" not in s.breakdown for s in early)
        assert all("plane_drift" not in s.instantaneous for s in states)
        assert states[-1].settled
        for group in ("plane_drift", "smoothness"):
            assert states[-1].breakdown[group] == pytest.approx(offline.breakdown[group], rel=1e-9, abs=1e-12), (demo.name, group)
        assert abs(states[-1].penalty / offline.penalty - 1.0) < 0.05, demo.name
        if demo.metadata["error"] == "jerky":
            [smoothness] = [m for m in grader.messages if m.group == "smoothness"]
            assert smoothness.text in offline.feedback and smoothness.t < demo.t[-1]


def test_update_uses_no_future_sample():
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", errors=["trunk_lean"], roles=["therapist", "erroneous"])
    trained = psmkit.train(demos)
    demo = next(d for d in demos if d.label == "erroneous")
    cut = demo.n_samples // 2
    changed = demo.with_(
        q=np.vstack([demo.q[:cut], demo.q[cut:] + 0.3]),
        signals={k: np.concatenate([v[:cut], v[cut:] - 0.2]) for k, v in demo.signals.items()},
    )
    _, states = replay(trained, demo)
    _, other = replay(trained, changed)
    for a, b in zip(states[:cut], other[:cut]):
        assert a == b
    assert states[-1].penalty != other[-1].penalty


def test_a_stream_at_100_hz_and_without_signals():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        demos = psmkit.load_dataset("synthetic", exercise="forward_raise", sample_rate=100.0)
        trained = psmkit.train(demos)
    demo = next(d for d in demos if d.metadata.get("error") == "reduced_range")
    grader, states = replay(trained, demo)
    assert grader.finish().penalty == psmkit.evaluate(trained, [demo])[0].penalty
    assert abs(states[-1].penalty / grader.finish().penalty - 1.0) < 0.05
    assert grader.messages and grader.messages[0].group == "range"
    bare = psmkit.stream(trained, name=demo.name, label=demo.label)
    with pytest.warns(UserWarning, match="lacks the signal"):
        for t, q, _ in samples(demo):
            state = bare.update(t, q)
    assert "trunk" not in state.breakdown and "range" in state.breakdown
    with pytest.warns(UserWarning):
        assert bare.finish().penalty == pytest.approx(psmkit.evaluate(trained, [demo.with_(signals={})])[0].penalty)


def test_a_rotation_progress_streams_and_finishes_as_offline():
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", roles=["therapist", "erroneous"], errors=["path_drift"])
    trained = psmkit.train(demos, evaluator={"name": "psm_penalty", "motion": "rotation"})
    assert trained.evaluator.space.motion == "rotation"
    for demo in demos[:4]:
        grader, states = replay(trained, demo)
        offline = psmkit.evaluate(trained, [demo])[0]
        assert grader.finish().penalty == offline.penalty
        assert np.isfinite(states[-1].penalty)


def test_bad_samples_and_unsupported_evaluators_are_refused():
    demos = psmkit.load_dataset("synthetic", exercise="scaption", roles=["therapist"])
    trained = psmkit.train(demos)
    grader = psmkit.stream(trained)
    signals = dict.fromkeys(demos[0].signals, 0.0)
    grader.update(0.0, demos[0].q[0], signals)
    with pytest.raises(psmkit.NonIncreasingTimeError):
        grader.update(0.0, demos[0].q[1], signals)
    with pytest.raises(psmkit.DimensionMismatchError):
        grader.update(0.1, demos[0].q[1][:3], signals)
    with pytest.raises(psmkit.DimensionMismatchError):
        grader.update(0.1, demos[0].q[1])
    with pytest.raises(psmkit.NonFiniteValuesError):
        grader.update(0.1, [np.nan, 0, 0, 0], signals)
    dtw = psmkit.train(demos, evaluator="dtw")
    with pytest.raises(psmkit.UnsupportedError, match="evaluator 'dtw' cannot grade while the movement is under way"):
        psmkit.stream(dtw)
    with pytest.raises(psmkit.UnsupportedError, match="progress: phase"):
        psmkit.stream(trained, {"name": "psm_penalty", "progress": "phase"}, training=demos)
    with pytest.raises(psmkit.ConfigError, match="training="):
        psmkit.stream(trained, "psm_penalty")
    fitted = psmkit.stream(trained, trained.evaluator)
    assert fitted.thresholds == trained.evaluator.thresholds


def test_replay_command_shows_the_stream_and_the_offline_result(tmp_path, capsys, monkeypatch):
    from psmkit.cli import main

    monkeypatch.setenv("COLUMNS", "160")
    train_dir = tmp_path / "train"
    assert main(["train", "dataset.exercise=lateral_raise", f"hydra.run.dir={train_dir.as_posix()}"]) == 0
    capsys.readouterr()
    run = tmp_path / "replay"
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise")
    index = next(i for i, d in enumerate(demos) if d.metadata.get("error") == "trunk_lean")
    assert main(["replay", f"model_path={train_dir / 'model'}", "dataset.exercise=lateral_raise",
                 f"demo_index={index}", "speed=0", f"hydra.run.dir={run.as_posix()}"]) == 0
    out = capsys.readouterr().out
    assert demos[index].name in out and "offline" in out and "leaned the trunk" in out
    record = json.loads((run / "replay.json").read_text())
    assert record["demonstration"] == demos[index].name
    assert record["messages"][0]["group"] == "lean_peak"
    assert record["offline"]["penalty"] == pytest.approx(psmkit.load_model(train_dir / "model").evaluator.score(demos[index]).penalty)
    assert abs(record["stream_penalty"] / record["offline"]["penalty"] - 1) < 0.05
    assert main(["replay", f"model_path={train_dir / 'model'}", "speed=-1", f"hydra.run.dir={run.as_posix()}"]) == 1
    assert "speed" in capsys.readouterr().err
