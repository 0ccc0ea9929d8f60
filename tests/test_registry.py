"""The plugin registry: built-ins, entry points, validation, broken plugins, switches."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from fixtures import install_distribution, write_distribution

import psmkit
from psmkit.interfaces import Basis, CharacteristicSpace
from psmkit.registry import AUTOLOAD_ENV, BLOCK_ENV, KINDS


@pytest.fixture(autouse=True)
def clean_environment(monkeypatch):
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(BLOCK_ENV, raising=False)


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A fresh directory on sys.path, standing in for site-packages."""
    directory = tmp_path / "site"
    directory.mkdir()
    monkeypatch.syspath_prepend(str(directory))
    return directory


# ------------------------------------------------------------------ fake implementations


class AlphaObjective(psmkit.BasisObjective):
    name = "alpha"

    def __init__(self, desired="zero"):
        self.desired = desired

    def fit(self, space, demos):
        return []

    def expert_value(self, basis, space, demo, domain=None):
        return 0.0


class BetaObjective(AlphaObjective):
    name = "beta"


class AbstractObjective(psmkit.BasisObjective):
    name = "abstract_one"


def plugin_registering(*classes, kind="objective"):
    class Plugin:
        @psmkit.hookimpl
        def psmkit_register(self, registry):
            for cls in classes:
                registry.add(kind, cls)

    return Plugin()


# ------------------------------------------------------------------------------- built-ins


def test_builtin_plugins_load_first_and_say_where_they_come_from():
    registry = psmkit.load_registry(autoload=False)
    assert registry.failures == []
    assert registry.plugin_manager.has_plugin("psmkit_plugins")
    builtins = registry.registrations()
    assert builtins, "the built-in plugin package registered nothing"
    for registration in builtins:
        assert registration.builtin and registration.plugin == "psmkit_plugins"
        assert (registration.distribution, registration.version) == ("psmkit", psmkit.__version__)
        assert isinstance(registration.cls, type) and issubclass(registration.cls, KINDS[registration.kind])
    # the names the default config composes are all built in
    for kind, name in [("model", "psm"), ("dataset", "synthetic"), ("learner", "consistency")]:
        assert name in registry.names(kind)
    for objective in psmkit.DEFAULTS["objectives"]:
        assert objective["name"] in registry.names("objective")


def test_unknown_name_lists_the_known_ones():
    registry = psmkit.load_registry(autoload=False, plugins=[plugin_registering(AlphaObjective, BetaObjective)])
    with pytest.raises(psmkit.PluginNotFoundError, match=r"no objective named 'gamma'; known: .*alpha, .*beta") as info:
        registry.get("objective", "gamma")
    assert isinstance(info.value, KeyError) and str(info.value).startswith("no objective")
    with pytest.raises(psmkit.PluginNotFoundError, match=r"unknown plugin kind 'widget'; kinds are \['constraint'"):
        registry.get("widget", "alpha")
    assert registry.get("objective", "beta") is BetaObjective
    assert registry.registration("objective", "beta").cls is BetaObjective


def test_create_passes_options_and_names_the_plugin_on_bad_ones():
    registry = psmkit.load_registry(autoload=False, plugins=[plugin_registering(AlphaObjective)])
    assert registry.create("objective", "alpha", desired="expert").desired == "expert"
    with pytest.raises(TypeError, match=r"objective 'alpha': .*unexpected keyword argument 'speed'"):
        registry.create("objective", "alpha", speed=3)


@pytest.mark.parametrize(
    ("cls", "kind", "match"),
    [
        (dict, "objective", r"registered as a objective must subclass psmkit.BasisObjective"),
        (AlphaObjective, "model", r"registered as a model must subclass psmkit.TrajectoryModel"),
        (AbstractObjective, "objective", r"AbstractObjective leaves abstract methods unimplemented: \['fit'\]"),
        (type("BadName", (AlphaObjective,), {"name": "Bad-Name"}), "objective", r"needs a class attribute name in snake_case, got 'Bad-Name'"),
        (type("NoName", (AlphaObjective,), {"name": ""}), "objective", r"snake_case, got ''"),
        (AlphaObjective, "gadget", r"unknown plugin kind 'gadget'"),
    ],
)
def test_validation_rejects_broken_contracts(cls, kind, match):
    registry = psmkit.load_registry(autoload=False)
    with pytest.raises(psmkit.PluginValidationError, match=match):
        registry.add(kind, cls)


def test_duplicate_names_are_refused_and_re_registering_the_same_class_is_harmless():
    registry = psmkit.load_registry(autoload=False, plugins=[plugin_registering(AlphaObjective)])
    registry.add_objective(AlphaObjective)
    impostor = type("Impostor", (AlphaObjective,), {"name": "alpha"})
    with pytest.raises(psmkit.PluginValidationError, match=r"objective name 'alpha' is already registered by plugin"):
        registry.add_objective(impostor)
    with pytest.raises(psmkit.PluginValidationError, match="already registered"):
        psmkit.load_registry(autoload=False, plugins=[plugin_registering(AlphaObjective), plugin_registering(impostor)])


# ----------------------------------------------------------------------------- entry points


class LineSpace(CharacteristicSpace):
    """One characteristic ``kinetic_energy(x) = p0 x + p1`` on cut points 0, 1, 2."""

    cut_points = np.array([0.0, 1.0, 2.0])
    dimension_names = ()
    n_params = 2

    def characteristics(self):
        return {"kinetic_energy": False}

    def model_map(self, characteristic, dim, x):
        return np.column_stack([x, np.ones_like(x)]), np.zeros_like(x)

    def expert_values(self, demo, characteristic, dim, x):
        return 3.0 * np.asarray(x)  # every demonstration: xdot^2 = 3 x

    def segment_domain(self, segment, demo=None, domain=None):
        return float(self.cut_points[segment]), float(self.cut_points[segment + 1])

    def desired(self, basis, x):
        return np.zeros_like(x)


def test_a_third_party_objective_is_found_through_its_entry_point_and_usable_by_name(site):
    install_distribution("psmkit_example", site)
    registry = psmkit.load_registry()
    registration = registry.registration("objective", "gentle_arrival")
    assert (registration.distribution, registration.version) == ("psmkit-example", "0.1.0")
    assert (registration.plugin, registration.builtin) == ("example", False)
    objective = registry.create("objective", "gentle_arrival", desired="zero")
    space = LineSpace()
    bases = objective.fit(space, [])
    assert bases == [Basis("gentle_arrival[1]", "arrival", "kinetic_energy", 1, None, True)]
    # model side: J(p) = integral_1^2 (p0 x + p1)^2 dx, so L^T L = [[7/3, 3/2], [3/2, 1]]
    L, r = objective.model_quadratic(bases[0], space)
    np.testing.assert_allclose(L.T @ L, [[7 / 3, 3 / 2], [3 / 2, 1.0]], atol=1e-12)
    np.testing.assert_allclose(r, 0.0)
    # expert side: integral_1^2 (3 x)^2 dx = 21
    assert objective.expert_value(bases[0], space, demo=None) == pytest.approx(21.0)


def test_a_broken_plugin_is_reported_and_does_not_break_unrelated_lookups(site):
    install_distribution("psmkit_broken", site)
    install_distribution("psmkit_example", site)
    with pytest.warns(
        psmkit.PluginLoadWarning,
        match=r"psmkit plugin 'broken' from psmkit-broken 0.0.1 failed to load and was skipped: "
        r"RuntimeError: psmkit_broken_plugin is broken on purpose",
    ):
        registry = psmkit.load_registry()
    [failure] = registry.failures
    assert (failure.plugin, failure.distribution, failure.version) == ("broken", "psmkit-broken", "0.0.1")
    assert failure.error == "RuntimeError: psmkit_broken_plugin is broken on purpose"
    assert registry.get("objective", "gentle_arrival").__name__ == "GentleArrival"
    assert "psm" in registry.names("model")
    with pytest.raises(psmkit.PluginNotFoundError, match=r"Plugins that failed to load: broken \(RuntimeError"):
        registry.get("objective", "missing")


def test_a_plugin_that_breaks_the_contract_or_shadows_a_builtin_is_a_load_failure(site):
    shadow = (
        "import psmkit\n"
        "from psmkit.objectives import CharacteristicObjective\n"
        "class MyEffort(CharacteristicObjective):\n"
        "    name = 'effort'\n"
        "    characteristic = 'effort'\n"
        "@psmkit.hookimpl\n"
        "def psmkit_register(registry):\n"
        "    registry.add_objective(MyEffort)\n"
    )
    not_a_model = "import psmkit\n@psmkit.hookimpl\ndef psmkit_register(registry):\n    registry.add_model(dict)\n"
    write_distribution(site, "psmkit-shadow", "1.0", {"shadow": "psmkit_shadow_plugin"}, {"psmkit_shadow_plugin.py": shadow})
    write_distribution(site, "psmkit-bad", "2.0", {"bad": "psmkit_bad_plugin"}, {"psmkit_bad_plugin.py": not_a_model})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        registry = psmkit.load_registry()
    failures = {f.plugin: f for f in registry.failures}
    assert sorted(failures) == ["bad", "shadow"]
    assert len([w for w in caught if issubclass(w.category, psmkit.PluginLoadWarning)]) == 2
    assert failures["shadow"].error.startswith(
        "PluginValidationError: plugin 'shadow' (psmkit-shadow 1.0): objective name 'effort' is already "
        "registered by plugin 'psmkit_plugins' (psmkit "
    )
    assert "built-in names cannot be shadowed" in failures["shadow"].error
    assert "plugin 'bad' (psmkit-bad 2.0)" in failures["bad"].error
    assert "must subclass psmkit.TrajectoryModel" in failures["bad"].error
    assert registry.registration("objective", "effort").builtin


def test_autoload_switch_and_block_list(site, monkeypatch):
    install_distribution("psmkit_example", site)
    install_distribution("psmkit_broken", site)
    monkeypatch.setenv(AUTOLOAD_ENV, "1")
    registry = psmkit.load_registry()
    assert "gentle_arrival" not in registry.names("objective") and registry.failures == []
    assert "psm" in registry.names("model")  # built-ins load with autoloading off
    assert "gentle_arrival" in psmkit.load_registry(autoload=True, block=["broken"]).names("objective")
    monkeypatch.delenv(AUTOLOAD_ENV)
    monkeypatch.setenv(BLOCK_ENV, "broken, example")
    with warnings.catch_warnings():
        warnings.simplefilter("error", psmkit.PluginLoadWarning)
        registry = psmkit.load_registry()
    assert registry.failures == [] and "gentle_arrival" not in registry.names("objective")
    monkeypatch.setenv(BLOCK_ENV, "broken")
    assert "gentle_arrival" in psmkit.load_registry().names("objective")
    assert psmkit.load_registry(block=["example", "broken"]).names("objective") == psmkit.load_registry(autoload=False).names("objective")


def test_registries_do_not_leak_between_sessions():
    first = psmkit.load_registry(autoload=False, plugins=[plugin_registering(AlphaObjective)])
    second = psmkit.load_registry(autoload=False)
    assert "alpha" in first.names("objective") and "alpha" not in second.names("objective")


def test_the_third_party_objective_trains_with_the_builtin_psm(site):
    install_distribution("psmkit_example", site)
    registry = psmkit.load_registry()
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", registry=registry)
    objectives = [*psmkit.DEFAULTS["objectives"], {"name": "gentle_arrival", "desired": "zero"}]
    trained = psmkit.train(demos, objectives=objectives, learner="uniform", evaluator=None, registry=registry)
    names = trained.weights.basis_names
    assert names[-1] == f"gentle_arrival[{trained.model.characteristic_space().n_segments - 1}]"
    assert sum(name.startswith("gentle_arrival") for name in names) == 1
    assert trained.weights.as_dict()[names[-1]] > 0
    assert trained.config["objectives"][-1] == {"name": "gentle_arrival", "desired": "zero"}


def test_a_broken_builtin_module_is_reported_and_the_others_still_load(monkeypatch):
    import psmkit_plugins

    monkeypatch.setattr(psmkit_plugins, "MODULES", (*psmkit_plugins.MODULES, "no_such_builtin"))
    with pytest.warns(psmkit.PluginLoadWarning, match="no_such_builtin"):
        registry = psmkit.load_registry(autoload=False)
    [failure] = registry.failures
    assert failure.plugin == "psmkit_plugins.no_such_builtin" and "ModuleNotFoundError" in failure.error
    assert "psm" in registry.names("model") and "synthetic" in registry.names("dataset")


def test_a_model_trained_with_a_third_party_objective_needs_that_plugin_to_load(site, tmp_path, monkeypatch):
    # docs/plugins.md "Saved models": loading needs every plugin the model used, else a
    # ModelFormatError naming it; here the objective's plugin is installed, then blocked.
    install_distribution("psmkit_example", site)
    demos = psmkit.load_dataset("synthetic", exercise="lateral_raise", people=0)
    objectives = [*psmkit.DEFAULTS["objectives"], {"name": "gentle_arrival", "desired": "zero"}]
    trained = psmkit.train(demos, objectives=objectives, registry=psmkit.load_registry())
    path = trained.save(tmp_path / "model")
    assert "gentle_arrival[4]" in psmkit.load_model(path).weights.as_dict()
    monkeypatch.setenv(BLOCK_ENV, "example")
    with pytest.raises(psmkit.ModelFormatError) as refused:
        psmkit.load_model(path)
    assert "the objective plugin 'gentle_arrival' (from psmkit-example 0.1.0)" in str(refused.value)
