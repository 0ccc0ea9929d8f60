"""Saving and loading trained models as plain data (JSON + NPZ, never pickle)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

import psmkit
from psmkit.model_io import FORMAT_VERSION, read_model_files, write_model_files

JOINTS = ("shoulder_flexion", "elbow_flexion")


class FakeModel(psmkit.TrajectoryModel):
    name = "fake_model"

    def __init__(self, gain: float = 2.0) -> None:
        self.gain = gain
        self.mean_pose = np.zeros(2)

    def fit(self, demos):
        self.joint_names = demos[0].joint_names
        self.mean_pose = np.mean([d.q.mean(axis=0) for d in demos], axis=0)
        return self

    def reproduce(self, start, goal=None, *, start_velocity=None, goal_velocity=None, constraints=()):
        t = np.linspace(0, 1, 11)
        q = np.outer(1 - t, start) + np.outer(t, self.mean_pose if goal is None else goal)
        return psmkit.Trajectory(t, q, np.zeros_like(q), np.zeros_like(q), self.joint_names)

    def controller(self, start, goal=None):
        return lambda q, qd: self.gain * (self.mean_pose - q)

    def to_data(self):
        return {"mean_pose": self.mean_pose}, {"gain": self.gain, "joint_names": list(self.joint_names)}

    @classmethod
    def from_data(cls, arrays, meta):
        model = cls(gain=meta["gain"])
        model.mean_pose = arrays["mean_pose"]
        model.joint_names = tuple(meta["joint_names"])
        return model


class FakeEvaluator(psmkit.Evaluator):
    name = "fake_distance"

    def __init__(self) -> None:
        self.reference = np.zeros(2)

    def fit(self, demos, model=None):
        self.reference = model.mean_pose.copy()
        return self

    def score(self, demo):
        penalty = float(np.linalg.norm(demo.q.mean(axis=0) - self.reference))
        return psmkit.Evaluation(demo.name, demo.label, penalty, {"position": penalty})

    def to_data(self):
        return {"reference": self.reference}, {"units": "rad"}

    @classmethod
    def from_data(cls, arrays, meta, model=None):
        evaluator = cls()
        evaluator.reference = arrays["reference"]
        return evaluator


class FakePlugin:
    @psmkit.hookimpl
    def psmkit_register(self, registry):
        registry.add_model(FakeModel)
        registry.add_evaluator(FakeEvaluator)


@pytest.fixture
def registry():
    return psmkit.load_registry(autoload=False, plugins=[FakePlugin()])


def demos():
    t = np.linspace(0, 1, 20)
    return [
        psmkit.Demonstration(t, np.column_stack([k * 0.1 + t, 0.5 * t]), JOINTS, label="therapist", name=f"d{k}")
        for k in range(3)
    ]


@pytest.fixture
def trained(registry):
    training = demos()
    model = FakeModel(gain=3.5).fit(training)
    weights = psmkit.LearnedWeights(np.array([0.25, 0.75]), ("effort[0]", "effort[1]"), "uniform", [{"iteration": 0}])
    evaluator = FakeEvaluator().fit(training, model)
    return psmkit.TrainedModel(model, weights, evaluator, {"model": {"name": "fake_model", "gain": 3.5}}, registry)


def test_round_trip_restores_model_weights_evaluator_and_config(tmp_path, registry, trained):
    path = trained.save(tmp_path / "saved")
    assert sorted(p.name for p in path.iterdir()) == ["arrays.npz", "model.json"]
    loaded = psmkit.load_model(path, registry=registry)
    assert isinstance(loaded.model, FakeModel) and loaded.model.gain == 3.5
    np.testing.assert_array_equal(loaded.model.mean_pose, trained.model.mean_pose)
    assert loaded.joint_names == JOINTS
    assert loaded.weights.as_dict() == {"effort[0]": 0.25, "effort[1]": 0.75}
    assert (loaded.weights.learner, loaded.weights.record, loaded.weights.converged) == ("uniform", [{"iteration": 0}], True)
    assert loaded.config == {"model": {"name": "fake_model", "gain": 3.5}}
    probe = demos()[2]
    assert loaded.evaluator.score(probe).penalty == pytest.approx(trained.evaluator.score(probe).penalty)
    assert psmkit.evaluate(loaded, [probe])[0].penalty == pytest.approx(0.1, abs=1e-12)


def test_metadata_is_plain_versioned_json(tmp_path, trained):
    document = json.loads((trained.save(tmp_path / "m") / "model.json").read_text())
    assert document["format"] == "psmkit-model"
    assert document["format_version"] == FORMAT_VERSION == 1
    assert document["psmkit_version"] == psmkit.__version__
    assert document["components"]["model"] == {
        "plugin": "fake_model",
        "distribution": "",
        "version": "",
        "meta": {"gain": 3.5, "joint_names": list(JOINTS)},
    }
    assert document["components"]["evaluator"]["plugin"] == "fake_distance"
    with np.load(tmp_path / "m" / "arrays.npz", allow_pickle=False) as archive:
        assert sorted(archive.files) == ["evaluator/reference", "model/mean_pose", "weights/values"]


def test_a_newer_format_version_is_refused(tmp_path, registry, trained):
    path = trained.save(tmp_path / "m")
    document = json.loads((path / "model.json").read_text())
    document["format_version"] = FORMAT_VERSION + 1
    (path / "model.json").write_text(json.dumps(document))
    with pytest.raises(psmkit.ModelFormatError, match=r"has format version 2; this psmkit reads up to 1. Upgrade psmkit"):
        psmkit.load_model(path, registry=registry)


def test_a_missing_plugin_is_named(tmp_path, trained):
    path = trained.save(tmp_path / "m")
    bare = psmkit.load_registry(autoload=False)
    with pytest.raises(
        psmkit.ModelFormatError,
        match=r"needs the model plugin 'fake_model', the evaluator plugin 'fake_distance', which are not installed",
    ):
        psmkit.load_model(path, registry=bare)


def test_a_missing_evaluator_plugin_is_named(tmp_path, trained):
    class ModelOnly:
        @psmkit.hookimpl
        def psmkit_register(self, registry):
            registry.add_model(FakeModel)

    path = trained.save(tmp_path / "m")
    registry = psmkit.load_registry(autoload=False, plugins=[ModelOnly()])
    with pytest.raises(psmkit.ModelFormatError, match=r"needs the evaluator plugin 'fake_distance'"):
        psmkit.load_model(path, registry=registry)


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda p: (p / "arrays.npz").unlink(), r"is not a saved psmkit model: expected model.json and arrays.npz"),
        (lambda p: (p / "model.json").write_text("{not json"), r"model.json is not valid JSON"),
        (lambda p: (p / "model.json").write_text('{"format": "other"}'), r"is not a psmkit model file \(format 'other'\)"),
        (lambda p: (p / "model.json").write_text('{"format": "psmkit-model", "format_version": "1"}'), "format version '1'"),
        (lambda p: (p / "arrays.npz").write_bytes(b"garbage"), r"arrays.npz: not a readable NPZ archive"),
    ],
)
def test_malformed_files(tmp_path, registry, trained, damage, match):
    path = trained.save(tmp_path / "m")
    damage(path)
    with pytest.raises(psmkit.ModelFormatError, match=match):
        psmkit.load_model(path, registry=registry)


def test_a_file_without_a_model(tmp_path, registry):
    path = write_model_files(tmp_path / "empty", {"components": {}}, {})
    with pytest.raises(psmkit.ModelFormatError, match="holds no trajectory model"):
        psmkit.load_model(path, registry=registry)


executed: list[str] = []


class Payload:
    """Unpickling this would run code."""

    def __reduce__(self):
        return (executed.append, ("unpickled",))


def test_loading_never_unpickles(tmp_path, registry, trained):
    path = trained.save(tmp_path / "m")
    np.savez(path / "arrays.npz", **{"model/mean_pose": np.array([Payload()], dtype=object)})  # a pickled array
    assert pickle.dumps(Payload())  # the payload really is picklable
    with pytest.raises(psmkit.ModelFormatError, match=r"arrays\.npz: member 'model/mean_pose\.npy' holds Python objects"):
        read_model_files(path)
    assert executed == []


def test_object_arrays_are_not_written(tmp_path):
    with pytest.raises(psmkit.ModelFormatError, match=r"array 'model/x' has dtype object"):
        write_model_files(tmp_path / "m", {}, {"model/x": np.array([{"a": 1}], dtype=object)})
