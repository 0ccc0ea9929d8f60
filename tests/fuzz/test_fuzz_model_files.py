"""Fuzz: loading mutated saved models.

Two real models are saved (``dmp`` + ``dtw``, and the default ``psm`` +
``psm_penalty``), then damaged: ``model.json`` as bytes or by replacing a
value anywhere in its tree, ``arrays.npz`` as bytes (zip structures first)
or by replacing one array with NaN, another shape or another dtype.
Loading must succeed or raise a psmkit error (a ModelFormatError for
anything malformed).
"""

from __future__ import annotations

import io
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
from conftest import run_case
from fixtures import minimum_jerk_demo
from hypothesis import given
from hypothesis import strategies as st
from mutations import mutated_bytes

import psmkit

REGISTRY = psmkit.load_registry(autoload=False)
_DEMOS = [minimum_jerk_demo(seed) for seed in range(3)]
_BASE = Path(tempfile.mkdtemp(prefix="fuzz_models_"))
MODELS = {
    "dmp": psmkit.train(_DEMOS, {"name": "dmp"}, evaluator="dtw", registry=REGISTRY).save(_BASE / "dmp"),
    "psm": psmkit.train(_DEMOS, registry=REGISTRY).save(_BASE / "psm"),
}
FILES = {
    name: {part: (path / part).read_bytes() for part in ("model.json", "arrays.npz")}
    for name, path in MODELS.items()
}
shutil.rmtree(_BASE, ignore_errors=True)

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**40), 2**40) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=5), children, max_size=3),
    max_leaves=6,
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


@st.composite
def damaged_json(draw: st.DrawFn, original: bytes) -> bytes:
    document = json.loads(original)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(document) if p]
        path = draw(st.sampled_from(paths))
        parent = document
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.integers(0, 4)) == 0 and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(json_values)
    return json.dumps(document).encode()


@st.composite
def damaged_arrays(draw: st.DrawFn, original: bytes) -> bytes:
    with np.load(io.BytesIO(original)) as archive:
        arrays = {key: archive[key] for key in archive.files}
    key = draw(st.sampled_from(sorted(arrays)))
    edit = draw(st.sampled_from(["nan", "shape", "dtype", "drop", "value"]))
    array = arrays[key]
    if edit == "nan" and array.size:
        array = array.astype(float)
        array.flat[draw(st.integers(0, array.size - 1))] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif edit == "shape":
        array = array.reshape(-1)[: draw(st.integers(0, array.size))]
    elif edit == "dtype":
        array = array.astype(draw(st.sampled_from([np.int8, np.complex128, np.bool_, np.float32, "U3"])))
    elif edit == "drop":
        del arrays[key]
        array = None
    elif array.size:
        array = array.astype(float)
        array.flat[draw(st.integers(0, array.size - 1))] = draw(st.floats(-1e12, 1e12))
    if array is not None:
        arrays[key] = array
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


@st.composite
def damaged_model(draw: st.DrawFn) -> tuple[str, dict[str, bytes]]:
    name = draw(st.sampled_from(sorted(FILES)))
    files = dict(FILES[name])
    part = draw(st.sampled_from(["model.json", "arrays.npz"]))
    if part == "model.json":
        files[part] = draw(st.one_of(damaged_json(files[part]), mutated_bytes(files[part])))
    else:
        files[part] = draw(st.one_of(damaged_arrays(files[part]), mutated_bytes(files[part], hot=200)))
    return name, files


@given(model=damaged_model())
def test_damaged_models_load_or_raise_a_psmkit_error(model):
    name, files = model
    directory = Path(tempfile.mkdtemp(prefix="fuzz_model_"))
    try:
        for part, payload in files.items():
            (directory / part).write_bytes(payload)
        run_case(f"model files ({name})", lambda: psmkit.load_model(directory, registry=REGISTRY))
    finally:
        shutil.rmtree(directory, ignore_errors=True)
