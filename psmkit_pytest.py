"""The pytest plugin of psmkit: contract tests and fixtures for plugin authors.

Registered through the ``pytest11`` entry point of psmkit's distribution, so
pytest loads it wherever psmkit is installed. It imports nothing of psmkit
until a test uses it, adds no option and no autouse fixture, and only touches
tests that ask for ``psmkit_contract`` or a ``psmkit_*`` fixture, so other
projects' test runs are unaffected (``-p no:psmkit`` switches it off).

Contract tests (see :mod:`psmkit.testing`)::

    from psmkit.testing import contract_tests
    test_psmkit_contracts = contract_tests(plugins=[my_plugin])

A test that takes the argument ``psmkit_contract`` is parametrised over the
contract cases, one test per check (``kind:name:check[@partner]``), of the
plugins its ``psmkit_contracts`` marker names (every registered plugin
without the marker); ``psmkit_contract.check()`` runs one.

Fixtures (session-scoped): ``psmkit_registry`` (:func:`psmkit.load_registry`),
``psmkit_reference`` (:class:`psmkit.testing.Reference`), ``psmkit_demonstrations``
(the reference demonstrations) and ``psmkit_trained`` (the reference model
trained on them with the default objectives, learner and evaluator).
"""

from __future__ import annotations

from typing import Any

import pytest


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "psmkit_contracts(plugins=(), only=None, autoload=None, reference=None, xfail=None): "
        "the plugins whose psmkit contracts parametrise the test's psmkit_contract argument (psmkit.testing)",
    )


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "psmkit_contract" not in metafunc.fixturenames:
        return
    from psmkit.testing import parametrize_contracts

    marker = metafunc.definition.get_closest_marker("psmkit_contracts")
    parametrize_contracts(metafunc, **(marker.kwargs if marker is not None else {}))


@pytest.fixture(scope="session")
def psmkit_registry() -> Any:
    """A registry of every installed plugin (built-ins and entry points)."""
    import psmkit

    return psmkit.load_registry()


@pytest.fixture(scope="session")
def psmkit_reference() -> Any:
    """What the contracts run on: :class:`psmkit.testing.Reference` with its defaults."""
    from psmkit.testing import Reference

    return Reference()


@pytest.fixture(scope="session")
def psmkit_demonstrations(psmkit_registry: Any, psmkit_reference: Any) -> Any:
    """The reference demonstrations (the built-in synthetic lateral raise by default)."""
    import psmkit

    spec = dict(psmkit_reference.dataset)
    return psmkit.load_dataset(spec.pop("name"), registry=psmkit_registry, **spec)


@pytest.fixture(scope="session")
def psmkit_trained(psmkit_registry: Any, psmkit_demonstrations: Any, psmkit_reference: Any) -> Any:
    """The reference model trained on the reference demonstrations (default objectives, learner, evaluator)."""
    import psmkit

    return psmkit.train(
        psmkit_demonstrations, dict(psmkit_reference.model), objectives=list(psmkit_reference.objectives),
        registry=psmkit_registry,
    )
