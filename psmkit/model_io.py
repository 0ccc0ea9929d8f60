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

from psmkit.errors import ModelFormatError, PluginNotFoundError, PsmkitError
from psmkit.npz_reader import read_npz

__all__ = ["FORMAT", "FORMAT_VERSION", "READABLE_VERSIONS", "write_model_files", "read_model_files"]

FORMAT = "psmkit-model"
FORMAT_VERSION = 1
#: Format versions this psmkit reads (it writes :data:`FORMAT_VERSION`).
READABLE_VERSIONS: tuple[int, ...] = (1,)
METADATA_FILE = "model.json"
ARRAYS_FILE = "arrays.npz"
#: Largest model.json [bytes] read; models store their arrays in the NPZ.
MAX_METADATA_BYTES = 64 * 2**20
#: Array kinds a model file may hold: booleans, integers, floats, strings.
#: Complex, structured, datetime and object arrays are refused.
ARRAY_KINDS = "biufUS"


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


def _check_array(key: str, array: np.ndarray, where: str) -> None:
    """The rules every array of a model file keeps, checked on writing and on reading."""
    if array.dtype.kind not in ARRAY_KINDS:
        raise ModelFormatError(
            f"{where}: array {key!r} has dtype {array.dtype}; a model file holds booleans, "
            "integers, floats or strings"
        )
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise ModelFormatError(
            f"{where}: array {key!r} holds {bad} NaN or infinite values; a model file holds "
            "finite numbers only"
        )


def write_model_files(path: str | Path, metadata: dict[str, Any], arrays: dict[str, np.ndarray]) -> Path:
    """Write ``metadata`` (JSON) and ``arrays`` (NPZ) into directory ``path``; return it.

    Raises
    ------
    ModelFormatError
        For an object, complex or otherwise non-plain array, a non-finite float
        array, or NaN or infinity in the metadata: what :func:`read_model_files`
        refuses is never written.
    """
    directory = Path(path)
    document = {"format": FORMAT, "format_version": FORMAT_VERSION, **_jsonable(metadata)}
    try:
        text = json.dumps(document, indent=2, sort_keys=True, allow_nan=False)
    except ValueError as error:
        raise ModelFormatError(
            f"the metadata of model {directory} holds NaN or infinity ({error}); it is stored as "
            "strict JSON"
        ) from None
    clean = {}
    for key, value in arrays.items():
        array = np.asarray(value)
        if array.dtype == object:
            raise ModelFormatError(f"array {key!r} has dtype object, which cannot be saved as plain data")
        _check_array(key, array, f"model {directory}")
        clean[key] = array
    directory.mkdir(parents=True, exist_ok=True)
    (directory / METADATA_FILE).write_text(text)
    np.savez_compressed(directory / ARRAYS_FILE, **clean)
    return directory


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def _read_metadata(meta_path: Path) -> dict[str, Any]:
    try:
        size = meta_path.stat().st_size
        if size > MAX_METADATA_BYTES:
            raise ModelFormatError(
                f"{meta_path} is {size} bytes, more than the {MAX_METADATA_BYTES} a model's metadata may take"
            )
        text = meta_path.read_bytes().decode("utf-8")
        metadata = json.loads(text, parse_constant=_refuse_constant)
    except UnicodeDecodeError as error:
        raise ModelFormatError(f"{meta_path} is not valid JSON: not UTF-8 text ({error})") from None
    except (ValueError, RecursionError) as error:  # JSONDecodeError is a ValueError
        raise ModelFormatError(f"{meta_path} is not valid JSON: {error}") from None
    except OSError as error:
        raise ModelFormatError(f"{meta_path} cannot be read: {error}") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        found = metadata.get("format") if isinstance(metadata, dict) else type(metadata).__name__
        raise ModelFormatError(f"{meta_path} is not a psmkit model file (format {found!r})")
    version = metadata.get("format_version")
    # bool is an int in Python: `true` must not read as version 1
    if type(version) is not int or version not in READABLE_VERSIONS:
        newer = type(version) is int and version > max(READABLE_VERSIONS)
        raise ModelFormatError(
            f"{meta_path} has format version {version!r}; this psmkit reads up to {FORMAT_VERSION}"
            + (". Upgrade psmkit to load it" if newer else f" (versions {list(READABLE_VERSIONS)})")
        )
    _check_structure(metadata, meta_path)
    return metadata


def _expect(value: Any, kind: type | tuple[type, ...], field: str, what: str, meta_path: Path) -> None:
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise ModelFormatError(f"{meta_path}: field {field!r} must be {what}, got {value!r:.80}")


def _check_structure(metadata: dict[str, Any], meta_path: Path) -> None:
    """The fields psmkit itself reads; each component's ``meta`` is its plugin's to check."""
    components = metadata.get("components", {})
    _expect(components, dict, "components", "a mapping of role to component", meta_path)
    for role, info in components.items():
        _expect(info, dict, f"components.{role}", "a mapping with 'plugin' and 'meta'", meta_path)
        plugin = info.get("plugin")
        if not isinstance(plugin, str) or not plugin:
            raise ModelFormatError(
                f"{meta_path}: field 'components.{role}.plugin' must name a plugin, got {plugin!r:.80}"
            )
        _expect(info.get("meta", {}), dict, f"components.{role}.meta", "a mapping", meta_path)
    weights = metadata.get("weights")
    if weights is not None:
        _expect(weights, dict, "weights", "a mapping or null", meta_path)
        _expect(weights.get("learner"), str, "weights.learner", "a learner name", meta_path)
        names = weights.get("basis_names")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ModelFormatError(
                f"{meta_path}: field 'weights.basis_names' must be a list of names, got {names!r:.80}"
            )
        _expect(weights.get("converged", True), bool, "weights.converged", "true or false", meta_path)
        _expect(weights.get("record", []), list, "weights.record", "a list", meta_path)
    _expect(metadata.get("config", {}), dict, "config", "a mapping", meta_path)


def read_model_files(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Read a saved model directory; return ``(metadata, arrays)``.

    Everything psmkit itself relies on is checked here: ``model.json`` is
    strict UTF-8 JSON (no NaN) with a known ``format_version`` (an int) and
    well-formed ``components`` and ``weights`` fields; every member of
    ``arrays.npz`` is a plain array (:data:`ARRAY_KINDS`) whose header agrees
    with its size, and float arrays are finite, as every writer stores them.

    Raises
    ------
    ModelFormatError
        If the files are missing or malformed, or the format version is not one this psmkit reads.
        The message names the file and, for arrays, the member.
    """
    directory = Path(path)
    meta_path = directory / METADATA_FILE
    arrays_path = directory / ARRAYS_FILE
    if not meta_path.is_file() or not arrays_path.is_file():
        raise ModelFormatError(
            f"{directory} is not a saved psmkit model: expected {METADATA_FILE} and {ARRAYS_FILE} in it"
        )
    metadata = _read_metadata(meta_path)
    arrays = read_npz(arrays_path, ModelFormatError, label=str(arrays_path))
    for key, array in arrays.items():
        _check_array(key, array, str(arrays_path))
    return metadata, arrays


def component_arrays(arrays: dict[str, np.ndarray], component: str) -> dict[str, np.ndarray]:
    """The arrays of one component, with the ``component/`` prefix removed."""
    prefix = component + "/"
    return {key[len(prefix):]: value for key, value in arrays.items() if key.startswith(prefix)}


def require_plugins(registry: Any, plugins: Any, path: Path | str) -> None:
    """Refuse a model whose recorded plugins are not all installed, naming each one's distribution.

    ``plugins`` is model.json's ``plugins`` list of ``{kind, name, distribution, version}``.
    """
    if not isinstance(plugins, list):
        raise ModelFormatError(f"{path}: model.json's 'plugins' is a {type(plugins).__name__}, not a list")
    missing = []
    for entry in plugins:
        if not isinstance(entry, dict) or not {"kind", "name"} <= set(entry):
            raise ModelFormatError(f"{path}: model.json's 'plugins' holds {entry!r}, not {{kind, name, ...}}")
        try:
            installed = str(entry["name"]) in registry.names(str(entry["kind"]))
        except (KeyError, PsmkitError):  # a kind this psmkit does not know
            installed = False
        if not installed:
            version = f" {entry['version']}" if entry.get("version") else ""
            source = f" (from {entry['distribution']}{version})" if entry.get("distribution") else ""
            missing.append(f"the {entry['kind']} plugin {entry['name']!r}{source}")
    if missing:
        raise ModelFormatError(
            f"model {path} needs {', '.join(missing)}, which {'is' if len(missing) == 1 else 'are'} not installed; "
            "install the distribution (psmkit plugins lists what is installed)"
        )


def require_plugin(registry: Any, kind: str, name: str, path: Path | str) -> type:
    """The plugin class a saved component needs, or a :class:`ModelFormatError` saying what to install."""
    try:
        return registry.get(kind, name)
    except PluginNotFoundError as error:
        raise ModelFormatError(
            f"model {path} needs the {kind} plugin {name!r}, which is not installed: {error}"
        ) from error
