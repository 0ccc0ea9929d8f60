"""Damaged or hostile model files of issue 16: every one is a ModelFormatError naming the file.

The model is a real ``dmp`` + ``dtw`` pair trained on a few minimum-jerk
demonstrations, saved, then damaged in the ways a mutation fuzzer found:
members that are not arrays, NaN where writers never put one, format
versions that are not known ints, weights that are not weights.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fixtures import minimum_jerk_demo

import psmkit
from psmkit.errors import ModelFormatError
from psmkit.model_io import write_model_files


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    demos = [minimum_jerk_demo(seed) for seed in range(3)]
    trained = psmkit.train(demos, {"name": "dmp"}, evaluator="dtw")
    return trained.save(tmp_path_factory.mktemp("model") / "dmp")


@pytest.fixture(scope="module")
def saved_psm(tmp_path_factory) -> Path:
    demos = [minimum_jerk_demo(seed) for seed in range(3)]
    return psmkit.train(demos).save(tmp_path_factory.mktemp("model") / "psm")


def copy(source: Path, target: Path) -> Path:
    target.mkdir(parents=True)
    for name in ("model.json", "arrays.npz"):
        (target / name).write_bytes((source / name).read_bytes())
    return target


def edit_json(path: Path, change) -> None:
    document = json.loads((path / "model.json").read_text())
    change(document)
    (path / "model.json").write_text(json.dumps(document))


def edit_arrays(path: Path, change) -> None:
    with np.load(path / "arrays.npz") as archive:
        arrays = {key: archive[key] for key in archive.files}
    change(arrays)
    np.savez_compressed(path / "arrays.npz", **arrays)


def test_the_saved_model_loads(saved):
    loaded = psmkit.load_model(saved)
    assert loaded.model.name == "dmp" and loaded.evaluator.name == "dtw"


@pytest.mark.parametrize("version", [0, -5, True, 1.0, "1", None, 2])
def test_format_version_must_be_a_known_int(saved, tmp_path, version):
    path = copy(saved, tmp_path / "m")
    edit_json(path, lambda d: d.__setitem__("format_version", version))
    with pytest.raises(ModelFormatError, match=rf"model\.json has format version {version!r:.4}.*; this psmkit reads up to 1"):
        psmkit.load_model(path)


@pytest.mark.parametrize(
    "damage, match",
    [
        (lambda p: (p / "model.json").write_bytes(b'{"format": "\xff\xfe"}'), r"model\.json is not valid JSON: not UTF-8"),
        (lambda p: (p / "model.json").write_text("[" * 100_000), r"model\.json is not valid JSON"),
        (lambda p: (p / "model.json").write_text('{"format": "psmkit-model", "format_version": NaN}'), r"NaN is not a JSON number"),
        (lambda p: (p / "arrays.npz").write_bytes((p / "arrays.npz").read_bytes()[:-300]), r"arrays\.npz: not a readable NPZ archive"),
        (lambda p: edit_json(p, lambda d: d["components"].__setitem__("model", [1])), r"field 'components\.model' must be a mapping"),
        (lambda p: edit_json(p, lambda d: d["components"]["model"].__setitem__("plugin", 7)), r"'components\.model\.plugin' must name a plugin"),
        (lambda p: edit_json(p, lambda d: d["components"]["model"]["meta"].pop("options")), r"the saved model 'dmp' could not be rebuilt .*KeyError"),
        (lambda p: edit_json(p, lambda d: d["components"]["evaluator"]["meta"].__setitem__("n_references", 9)), r"m: dtw: saved data lacks arrays \['reference_3'"),
        (lambda p: edit_arrays(p, lambda a: a.__setitem__("model/goals", a["model/goals"] * np.nan)), r"array 'model/goals' holds 12 NaN or infinite values"),
        (lambda p: edit_arrays(p, lambda a: a.__setitem__("evaluator/scale", a["evaluator/scale"] + 1j)), r"array 'evaluator/scale' has dtype complex128"),
    ],
)
def test_damaged_files(saved, tmp_path, damage, match):
    path = copy(saved, tmp_path / "m")
    damage(path)
    with pytest.raises(ModelFormatError, match=match):
        psmkit.load_model(path)


def test_a_corrupt_member_names_the_member(saved, tmp_path):
    path = copy(saved, tmp_path / "m")
    raw = bytearray((path / "arrays.npz").read_bytes())
    info = zipfile.ZipFile(path / "arrays.npz").getinfo("evaluator/reference_0.npy")
    start = info.header_offset + 30 + len(info.filename) + 10
    raw[start : start + 64] = bytes(range(64))
    (path / "arrays.npz").write_bytes(bytes(raw))
    with pytest.raises(ModelFormatError, match=r"arrays\.npz: member 'evaluator/reference_0\.npy' is not a readable array"):
        psmkit.load_model(path)


@pytest.mark.parametrize(
    "values, match",
    [
        (lambda w: w[:-1], r"'weights/values' has dtype float64 and shape \(54,\); expected 55 real numbers"),
        (lambda w: -w, r"holds negative weights"),
        (lambda w: w * np.inf, r"array 'weights/values' holds \d+ NaN or infinite values"),
        (lambda w: w.astype(str), r"'weights/values' has dtype <U\d+"),
    ],
)
def test_learned_weights_are_checked(saved_psm, tmp_path, values, match):
    path = copy(saved_psm, tmp_path / "m")
    edit_arrays(path, lambda a: a.__setitem__("weights/values", values(a["weights/values"])))
    with pytest.raises(ModelFormatError, match=match):
        psmkit.load_model(path)


def test_nan_in_the_psm_desired_grid_or_the_evaluator_tables_is_refused(saved_psm, tmp_path):
    for key in ("model/desired_grid", "evaluator/tables"):
        path = copy(saved_psm, tmp_path / key.replace("/", "_"))

        def poison(arrays, key=key):
            arrays[key] = arrays[key].copy()
            arrays[key].flat[3] = np.nan

        edit_arrays(path, poison)
        with pytest.raises(ModelFormatError, match=rf"array '{key}' holds 1 NaN or infinite values"):
            psmkit.load_model(path)


def test_writers_store_only_what_readers_accept(tmp_path):
    with pytest.raises(ModelFormatError, match=r"array 'model/x' holds 1 NaN"):
        write_model_files(tmp_path / "a", {}, {"model/x": np.array([1.0, np.nan])})
    with pytest.raises(ModelFormatError, match=r"holds NaN or infinity"):
        write_model_files(tmp_path / "b", {"config": {"v": float("inf")}}, {})
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_a_huge_basis_count_in_a_saved_dmp_is_refused_at_once(saved, tmp_path):
    # the fuzzer found a mutated n_basis that made loading take 68 s (the basis was built first)
    import time

    path = copy(saved, tmp_path / "m")
    edit_json(path, lambda d: d["components"]["model"]["meta"]["options"].__setitem__("n_basis", 300_000_000))
    started = time.monotonic()
    with pytest.raises(ModelFormatError, match=r"dmp: weights have shape \(4, 20\), expected \(4, 300000000\)"):
        psmkit.load_model(path)
    assert time.monotonic() - started < 1.0
