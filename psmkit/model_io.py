"""Saving and loading trained models as plain data.

A saved model is a directory with two files:

``model.json``
    metadata: ``format`` (``"psmkit-model"``), ``format_version``, the psmkit
    version, for each component (trajectory model, evaluator) the plugin
    name, its distribution and version and its JSON metadata, the learned
    weights with their basis names, and the resolved config.
``arrays.npz``
    every array, keyed ``<component>/<key>``, read with ``allow_pickle=False``.

Loading never unpickles or executes anything: components are rebuilt by
their registered plugin's ``from_data``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from psmkit.errors import ModelFormatError, PluginNotFoundError

__all__ = ["FORMAT", "FORMAT_VERSION", "write_model_files", "read_model_files"]

FORMAT = "psmkit-model"
FORMAT_VERSION = 1
METADATA_FILE = "model.json"
ARRAYS_FILE = "arrays.npz"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def write_model_files(path: str | Path, metadata: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """Write ``metadata`` (JSON) and ``arrays`` (NPZ) into directory ``path``; return it."""
    directory = Path(path)
    directory.mkdir(parents=True, exist_ok=True)
    document = {"format": FORMAT, "format_version": FORMAT_VERSION, **_jsonable(metadata)}
    (directory / METADATA_FILE).write_text(json.dumps(document, indent=2, sort_keys=True))
    clean = {}
    for key, value in arrays.items():
        array = np.asarray(value)
        if array.dtype == object:
            raise ModelFormatError(f"array {key!r} has dtype object, which cannot be saved as plain data")
        clean[key] = array
    np.savez_compressed(directory / ARRAYS_FILE, **clean)
    return directory


def read_model_files(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a saved model directory; return ``(metadata, arrays)``.

    Raises
    ------
    ModelFormatError
        If the files are missing or malformed, or the format version is newer than this psmkit.
    """
    directory = Path(path)
    meta_path = directory / METADATA_FILE
    arrays_path = directory / ARRAYS_FILE
    if not meta_path.is_file() or not arrays_path.is_file():
        raise ModelFormatError(
            f"{directory} is not a saved psmkit model: expected {METADATA_FILE} and {ARRAYS_FILE} in it"
        )
    try:
        metadata = json.loads(meta_path.read_text())
    except json.JSONDecodeError as error:
        raise ModelFormatError(f"{meta_path} is not valid JSON: {error}") from error
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise ModelFormatError(f"{meta_path} is not a psmkit model file (format {metadata.get('format')!r})")
    version = metadata.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise ModelFormatError(
            f"{meta_path} has format version {version!r}; this psmkit reads up to {FORMAT_VERSION}. "
            "Upgrade psmkit to load it"
        )
    try:
        with np.load(arrays_path, allow_pickle=False) as archive:
            arrays = {key: archive[key] for key in archive.files}
    except (ValueError, OSError) as error:
        raise ModelFormatError(f"{arrays_path} could not be read as plain arrays: {error}") from error
    return metadata, arrays


def component_arrays(arrays: dict[str, np.ndarray], component: str) -> dict[str, np.ndarray]:
    """The arrays of one component, with the ``component/`` prefix removed."""
    prefix = component + "/"
    return {key[len(prefix):]: value for key, value in arrays.items() if key.startswith(prefix)}


def require_plugin(registry: Any, kind: str, name: str, path: Path | str) -> type:
    """The plugin class a saved component needs, or a :class:`ModelFormatError` saying what to install."""
    try:
        return registry.get(kind, name)
    except PluginNotFoundError as error:
        raise ModelFormatError(
            f"model {path} needs the {kind} plugin {name!r}, which is not installed: {error}"
        ) from error
