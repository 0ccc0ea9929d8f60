"""The contract tests of psmkit.testing: over the built-in plugins, and what they catch.

The built-ins run through the pytest plugin (one test per case,
``kind:name:check[@partner]``); known failures are marked in tests/conftest.py.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fixtures import install_distribution

import psmkit
from psmkit.cli import main
from psmkit.kinematics import ARM_JOINTS
from psmkit.registry import AUTOLOAD_ENV, BLOCK_ENV
from psmkit.testing import (
    CONTRACTS,
    PARTNERS,
    Case,
    ContractSuite,
    FakeWeightProblem,
    Reference,
    adaptive_integral,
    contract_tests,
    raise_motion,
)

test_builtin_contracts = contract_tests(autoload=False)


def _rotation_demonstrations() -> str:
    """A folder of shoulder rotations with the arm held abducted (therapist/, correct/, erroneous/).

    The built-in set has raises only, where ``elevation_hold`` (a family of rotation
    exercises) gives no bases; its contracts run on these instead. Written once per session.
    """
    import tempfile

    from psmkit_plugins.dataset_files import write_npz

    root = Path(tempfile.mkdtemp(prefix="psmkit_rotation_"))
    rng = np.random.default_rng(0)
    for label, reach, held, count in (("therapist", 1.2, 1.5, 3), ("correct", 1.15, 1.45, 2), ("erroneous", 0.7, 1.0, 2)):
        for index in range(count):
            ramp = raise_motion(reach * (1 + 0.03 * index), low=-0.3, others=(0.0, 0.0, 0.0), seed=index)[:, 0]
            T = ramp.size
            q = np.column_stack([
                np.full(T, held) + 0.01 * rng.standard_normal(T),   # abduction held (the elevation)
                np.full(T, 0.1),                                     # flexion
                ramp,                                                # internal rotation: the main motion
                np.full(T, 1.5),                                     # elbow bent 90 degrees
            ])
            write_npz(root / label / f"rep{index + 1:02d}.npz", np.arange(T) / 100.0, q, ARM_JOINTS)
    return str(root)


test_rotation_contracts = contract_tests(
    only=["objective:elevation_hold"],
    autoload=False,
    reference=Reference(dataset={"name": "files", "path": _rotation_demonstrations()}),
)


@pytest.fixture
def site(tmp_path, monkeypatch):
    """A fresh directory on sys.path, standing in for site-packages."""
    monkeypatch.delenv(AUTOLOAD_ENV, raising=False)
    monkeypatch.delenv(BLOCK_ENV, raising=False)
    directory = tmp_path / "site"
    directory.mkdir()
    monkeypatch.syspath_prepend(str(directory))
    return directory


def test_psmkit_plugins_check_names_the_plugin_and_the_contract_each_broken_plugin_breaks(site, capsys):
    install_distribution("psmkit_broken_contracts", site)
    assert main(["plugins", "--check", "--only", "broken_contracts"]) == 1
    out = capsys.readouterr().out
    assert "stuck_model" in out and "ignored_arrival" in out and "forgetful_distance" in out
    lines = " ".join(out.split())  # rich wraps long lines
    assert re.search(
        r"FAILED model:stuck_model:reproduces: model 'stuck_model' \(plugin 'broken_contracts', "
        r"psmkit-broken-contracts 0\.0\.1\) broke the contract reproduces: the reproduction from the start to the goal "
        r"of '[^']+' ends [0-9.]+ rad from the goal \(shoulder_abduction; tolerance 0\.01 rad\)",
        lines,
    )
    assert (
        "broke the contract changes_qp: raising its weights tenfold left the optimal plan unchanged "
        "(relative change 0): the model's QP does not use this family's model_quadratic"
    ) in lines
    assert re.search(r"broke the contract round_trip@none: after save and load '[^']+' scores [0-9.e-]+, before", lines)
    assert "broke the contract round_trip@psm" in lines
    # the same through --json
    assert main(["plugins", "--check", "--only", "stuck_model", "--json"]) == 1
    document = json.loads(capsys.readouterr().out)
    [plugin] = document["plugins"]
    assert (plugin["name"], plugin["kind"], plugin["passed"], plugin["applicable"]) == ("stuck_model", "model", 5, 6)
    statuses = {c["case"]: c["status"] for c in plugin["checks"]}
    assert statuses["model:stuck_model:reproduces"] == "failed"
    assert statuses["model:stuck_model:constraint@robot_limits"] == "passed"  # refused, as it should be
    assert document["failures"][0].startswith("model 'stuck_model' (plugin 'broken_contracts'")


def test_psmkit_plugins_check_passes_a_good_plugin_and_refuses_unknown_names(capsys):
    assert main(["plugins", "--check", "--only", "learner:uniform"]) == 0
    out = capsys.readouterr().out
    assert "uniform" in out and "3/3" in out and "3 passed, 0 failed, 0 n/a" in out
    assert main(["plugins", "--check", "--only", "no_such_plugin"]) == 2
    assert main(["plugins", "--only", "uniform"]) == 2  # --only needs --check


def run(command: list[str], cwd, **env) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300, env={**os.environ, **env})


def test_the_pytest_plugin_imports_nothing_and_leaves_other_projects_alone(tmp_path):
    light = run([sys.executable, "-c", "import sys, psmkit_pytest; print(sorted(m for m in sys.modules if m.startswith(('psmkit', 'numpy'))))"], tmp_path)
    assert light.returncode == 0 and light.stdout.strip() == "['psmkit_pytest']", light.stderr
    (tmp_path / "test_other.py").write_text(textwrap.dedent(
        """
        import sys

        def test_nothing_of_psmkit_is_loaded(request):
            assert request.config.pluginmanager.has_plugin("psmkit")  # registered through pytest11
            assert not any(m == "psmkit" or m.startswith("psmkit.") for m in sys.modules)
        """
    ))
    result = run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "test_other.py"], tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "1 passed" in result.stdout and "warning" not in result.stdout.lower()


def test_contract_tests_in_a_plugin_authors_suite_fail_skip_and_xfail(site, tmp_path):
    """What an author's pytest run shows: one test per case, the reason in the failure, known ones xfailed."""
    install_distribution("psmkit_broken_contracts", site)
    (tmp_path / "test_mine.py").write_text(textwrap.dedent(
        """
        import psmkit_broken_contracts
        from psmkit.testing import contract_tests

        test_psmkit_contracts = contract_tests(
            plugins=[psmkit_broken_contracts],
            only=["stuck_model", "forgetful_distance"],
            xfail={
                "evaluator:forgetful_distance:round_trip@none": "forgets its spread when saved",
                "model:stuck_model:controller": "not broken: a strict xfail that passes fails",
            },
        )
        """
    ))
    result = run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-rfEX", "test_mine.py"], tmp_path,
        PYTHONPATH=str(site), COLUMNS="400",
    )
    out = " ".join(result.stdout.split())
    assert result.returncode == 1, result.stdout + result.stderr
    assert "6 failed, 14 passed, 1 xfailed" in out
    assert "FAILED test_mine.py::test_psmkit_contracts[model:stuck_model:reproduces]" in out
    assert re.search(
        r"model 'stuck_model' \(plugin 'psmkit_broken_contracts'\) broke the contract reproduces: the reproduction "
        r"from the start to the goal of '[^']+' ends [0-9.]+ rad from the goal",
        out,
    )
    assert "FAILED test_mine.py::test_psmkit_contracts[evaluator:forgetful_distance:round_trip@psm]" in out
    assert "[XPASS(strict)] not broken: a strict xfail that passes fails" in out


def test_cases_cover_the_declared_contracts_and_partners():
    registry = psmkit.load_registry(autoload=False)
    suite = ContractSuite(registry)
    cases = suite.cases()
    seen = {(c.kind, c.check) for c in cases}
    assert seen == {(kind, check) for kind, checks in CONTRACTS.items() for check in checks}
    assert {(c.kind, c.check) for c in cases if c.partner} == set(PARTNERS)
    ids = [c.id for c in cases]
    assert len(ids) == len(set(ids))
    assert "constraint:robot_limits:holds@psm" in ids and "constraint:robot_limits:holds@dmp" not in ids
    assert "model:dmp:constraint@robot_limits" in ids  # where it must be refused
    assert "evaluator:dtw:round_trip@none" in ids
    assert Case("objective", "trunk_tilt", "evaluation_only") in cases and Case("objective", "trunk_tilt", "changes_qp") not in cases


def test_adaptive_integral_is_accurate_across_jumps_and_kinks():
    def jump(x):
        return np.where(x < 0.3, 1.0, 4.0) * x**2

    exact = 0.3**3 / 3 + 4 * (1 - 0.3**3) / 3
    assert adaptive_integral(jump, 0.0, 1.0) == pytest.approx(exact, rel=1e-9)
    assert adaptive_integral(lambda x: np.abs(x - 0.123), -1.0, 2.0) == pytest.approx((1.123**2 + 1.877**2) / 2, rel=1e-9)
    assert adaptive_integral(np.sin, 0.0, np.pi) == pytest.approx(2.0, rel=1e-12)
    assert adaptive_integral(np.sin, 1.0, 1.0) == 0.0


def test_the_fake_weight_problem_is_a_real_small_ioc_problem():
    problem = FakeWeightProblem(4)
    assert problem.capabilities == frozenset() and problem.n_demonstrations == 4
    assert problem.expert_values.shape == (4, 4) and np.all(problem.expert_values > 0)
    low, high = problem.solve_inner(np.array([1.0, 1.0, 1.0, 1.0]), 0), problem.solve_inner(np.array([10.0, 1.0, 1.0, 1.0]), 0)
    assert high[0] <= low[0] and high[3] == 0.0  # raising a weight lowers its cost; evaluation-only has none
    with pytest.raises(psmkit.UnsupportedError):
        problem.leave_one_out_values()


def test_raise_motion_rests_rises_and_holds():
    q = raise_motion(1.8, rest=10, rise=20, hold=5, lower=True, tail=7)
    assert q.shape == (10 + 20 + 5 + 20 + 7, 4)
    assert q[0, 0] == pytest.approx(0.2) and q[30, 0] == pytest.approx(1.8) and q[-1, 0] == pytest.approx(0.2)
    np.testing.assert_allclose(q[:, 1:], np.tile([0.1, 0.2, 0.5], (len(q), 1)))


def test_the_fixtures_give_the_reference(psmkit_registry, psmkit_reference, psmkit_demonstrations, psmkit_trained):
    assert psmkit_reference.dataset == psmkit.DEFAULTS["dataset"]
    assert {d.label for d in psmkit_demonstrations} >= {"therapist", "correct", "erroneous"}
    assert psmkit_trained.model.name == psmkit_reference.model_name == psmkit.DEFAULTS["model"]["name"]
    assert psmkit_trained.registry is psmkit_registry and psmkit_trained.evaluator is not None
