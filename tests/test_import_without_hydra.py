"""The core needs no Hydra: `import psmkit` and the plain commands work with it unavailable."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

BLOCK_HYDRA = textwrap.dedent(
    """
    import sys
    for name in ("hydra", "omegaconf"):
        sys.modules[name] = None  # any `import hydra` now raises ImportError
    """
)


def run_python(code: str, block_hydra: bool = False) -> subprocess.CompletedProcess:
    source = (BLOCK_HYDRA if block_hydra else "") + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", source], capture_output=True, text=True, timeout=180)


def test_the_api_and_the_plain_commands_work_with_hydra_blocked():
    result = run_python(
        """
        try:
            import hydra  # noqa: F401
            raise SystemExit("the block did not work")
        except ImportError:
            pass
        import psmkit, psmkit.runconfig, psmkit.job
        from psmkit.cli import main
        registry = psmkit.load_registry()
        assert registry.failures == [], registry.failures
        config = {"dataset": {"name": "synthetic", "exercise": "lateral_raise"}}
        demos = psmkit.runconfig.load_dataset_from_config(config, registry=registry)
        assert demos and "therapist" in {d.label for d in demos}
        assert main(["train"]) == 2
        sys.exit(main(["plugins", "--json"]))
        """,
        block_hydra=True,
    )
    assert result.returncode == 0, result.stderr
    assert any(p["name"] == "psm" for p in json.loads(result.stdout)["plugins"])
    assert "psmkit train needs Hydra" in result.stderr and "pip install hydra-core" in result.stderr


def test_importing_psmkit_and_its_plugins_does_not_import_hydra():
    result = run_python(
        """
        import sys, psmkit
        psmkit.load_registry()
        print(sorted(m for m in sys.modules if m.split(".")[0] in ("hydra", "omegaconf")))
        """
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
