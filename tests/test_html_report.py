"""report.html: one self-contained page per run of the main job, checked in headless Chromium.

The browser test drives Debian's chromium (``/usr/bin/chromium``, installed by
``.ci/run``) through the ``playwright`` package of the test extra, which never
downloads a browser of its own. Without a chromium binary the browser test is
skipped, except under ``CI=true``, where it fails.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from fixtures import TOY_CONF, install_distribution

from psmkit.html_report import HTML_REPORT_FILE, write_html_report
from psmkit.interfaces import Evaluation, PenaltyCurve

CI = os.environ.get("CI") == "true"
CHROMIUM_FLAGS = [
    "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
EXERCISES = ("lateral_raise", "scaption")
GROUPS = ("trunk", "plane", "elbow", "rhythm")


def chromium_binary() -> str | None:
    for candidate in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if candidate and Path(candidate).is_file():
            return candidate
    return None


def _evaluation(exercise: str, label: str, index: int, rng: np.random.Generator, points: int = 400) -> Evaluation:
    """An execution with a penalty curve per group; erroneous ones peak late in ``rhythm``."""
    phase = np.linspace(0.0, 1.0, points)
    curves = {}
    for k, group in enumerate(GROUPS):
        values = 0.02 * (1 + k) * (1 + 0.3 * np.sin(6 * phase + index))
        if label == "erroneous" and group == "rhythm":
            values = values + (1 + index) * np.exp(-((phase - 0.8) / 0.05) ** 2)
        curves[group] = PenaltyCurve(phase=phase, time=1.1 * phase, values=values)
    penalty = float(np.exp(rng.normal(-1.0, 0.3) if label == "correct" else rng.normal(1.0, 0.6)))
    feedback = [f"raised the arm {10 + index} degrees less than the therapist"] if label == "erroneous" else []
    return Evaluation(
        name=f"{exercise}/{label}_{index:02d}", label=label, penalty=penalty,
        breakdown={group: float(curve.values.mean()) for group, curve in curves.items()},
        curves=curves, feedback=feedback,
    )


def _png(path: Path, colour: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 2))
    ax.plot([0, 1, 2], [0, 1, 0], color=colour)
    fig.savefig(path, dpi=60)
    plt.close(fig)
    return path


def _small_run(directory: Path) -> tuple[dict, dict[str, list[Evaluation]], dict[str, str]]:
    """What run_experiment hands write_html_report, for two exercises (figures as small PNGs)."""
    rng = np.random.default_rng(0)
    directory.mkdir(parents=True, exist_ok=True)
    evaluations = {
        exercise: [_evaluation(exercise, label, i, rng) for label, n in (("correct", 4), ("erroneous", 6)) for i in range(n)]
        for exercise in EXERCISES
    }
    # a name that must be escaped, not run
    evaluations["scaption"][0].name = "scaption/<script>alert(1)</script>"
    figures = {"penalties": _png(directory / "penalties.png", "tab:red").name}
    for exercise in EXERCISES:
        figures[f"reproduction/{exercise}"] = _png(directory / f"reproduction_{exercise}.png", "tab:blue").name
        figures[f"feedback/{exercise}"] = _png(directory / f"feedback_{exercise}.png", "tab:green").name
    models = {"psm": (0.03, 1.1), "dmp": (0.04, 1.6)}
    reproduction = {
        exercise: {
            "models": {
                m: {"n": 3, "n_failed": 0, "rmse": r, "dtw": 0.5, "duration": d, "demonstration_duration": 1.0}
                for m, (r, d) in models.items()
            },
            "constrained": {
                "velocity_limit": {
                    "psm": {"n": 1, "n_failed": 0, "duration": 1.6, "duration_ratio": 1.45, "peak_phase_speed": 1.41},
                    "dmp": {"n": 1, "n_failed": 1, "duration": None, "peak_phase_speed": None},
                }
            },
        }
        for exercise in EXERCISES
    }
    evaluation = {}
    for exercise, scored in evaluations.items():
        penalties = {label: [e.penalty for e in scored if e.label == label] for label in ("correct", "erroneous")}
        evaluation[exercise] = {
            name: {
                "auroc": auroc,
                "log_penalty": {label: {"mean": float(np.mean(np.log(v)))} for label, v in penalties.items()},
                "spread_correct": 0.3,
                "penalties": penalties,
                "protocols": {"within": {"mean": auroc - 0.05}, "cross": {"mean": auroc - 0.1}},
            }
            for name, auroc in (("psm_penalty", 0.95), ("dtw", 0.8))
        }
    metrics = {
        "experiment": "small",
        "labels": {"negative": "correct", "positive": "erroneous"},
        "components": {
            "model": {"name": "psm"}, "dataset": {"name": "synthetic"}, "objectives": [{"name": "effort"}],
            "learner": {"name": "consistency"}, "evaluator": {"name": "psm_penalty"},
        },
        "exercises": {
            exercise: {"auroc": 0.95, "n_demonstrations": {"correct": 4, "erroneous": 6}} for exercise in EXERCISES
        },
        "mean_auroc": 0.95,
        "reproduction": reproduction,
        "evaluation": evaluation,
        "summary": {
            "rmse": {"psm": 0.03, "dmp": 0.04}, "dtw": {"psm": 0.5, "dmp": 0.5}, "duration": {"psm": 1.1, "dmp": 1.6},
            "limited_duration": {"psm/velocity_limit": 1.6}, "auroc": {"psm_penalty": 0.95, "dtw": 0.8},
            "spread_correct": {"psm_penalty": 0.3, "dtw": 0.3}, "auroc_within": {"psm_penalty": 0.9, "dtw": 0.75},
            "auroc_cross": {"psm_penalty": 0.85, "dtw": 0.7}, "auroc_cohort": {},
        },
        "figures": figures,
        "timings_s": {"total": 1.0},
        "psmkit_version": "0.1.0",
    }
    return metrics, evaluations, figures


@pytest.fixture
def small_report(tmp_path) -> Path:
    metrics, evaluations, figures = _small_run(tmp_path / "run")
    return write_html_report(metrics, evaluations, figures, tmp_path / "run")


def test_the_page_is_self_contained_with_a_card_per_execution(small_report):
    html = small_report.read_text(encoding="utf-8")
    assert small_report.name == HTML_REPORT_FILE
    # nothing to fetch: figures are data URIs, no external style sheet or script, no script at all
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)
    assert "<script" not in html and "<link" not in html
    sources = re.findall(r'<img src="([^"]*)"', html)
    assert len(sources) == 1 + 2 * len(EXERCISES) and all(s.startswith("data:image/png;base64,") for s in sources)
    # the key numbers, in words and tables
    assert "0.950" in html and "within a person 0.900" in html and "across people 0.850" in html
    # protocol columns only where the run has them (no cohort here)
    assert "<th>within AUROC</th>" in html and "<th>cross AUROC</th>" in html and "cohort AUROC" not in html
    for exercise in ("Lateral raise", "Scaption"):
        assert f"<h2>{exercise}</h2>" in html
    # one card per graded execution, collapsed per exercise, each with its bar and its curve
    assert html.count('<details class="cards">') == len(EXERCISES)
    assert "<details class=\"cards\" open" not in html
    assert html.count("<article class=\"card") == 20
    assert html.count('<svg class="bar"') == 20 and html.count('<svg class="plot"') == 20
    assert "raised the arm 15 degrees less than the therapist" in html and "above the correct range" in html
    # names are escaped; curves are cut to at most 101 points per group
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    points = [len(p.split()) for p in re.findall(r'<polyline points="([^"]*)"', html)]
    assert len(points) == 20 * len(GROUPS) and max(points) <= 101


def test_a_run_without_reproduction_curves_or_figures_still_renders(tmp_path):
    metrics, evaluations, _ = _small_run(tmp_path / "run")
    metrics["reproduction"], metrics["summary"]["rmse"] = {}, {}
    for scored in evaluations.values():
        for e in scored:
            e.curves = {}
    path = write_html_report(metrics, evaluations, {"penalties": "missing.png"}, tmp_path / "run")
    html = path.read_text(encoding="utf-8")
    assert "<img" not in html and '<svg class="plot"' not in html and "How well the robot" not in html
    assert html.count("<article class=\"card") == 20


def test_the_main_job_writes_report_html_beside_report_md(tmp_path, monkeypatch):
    from psmkit.cli import main

    monkeypatch.syspath_prepend(str(install_distribution("psmkit_toy", tmp_path / "site")))
    out_dir = tmp_path / "run"
    toy = [f"hydra.searchpath=[file://{TOY_CONF.as_posix()}]", "model=toy_mean", "dataset=toy", "evaluator=toy_distance"]
    arguments = ["run", *toy, "dataset.exercise=all", "experiment.exercises=[reach,wave]", f"hydra.run.dir={out_dir.as_posix()}"]
    assert main(arguments) == 0
    metrics = json.loads((out_dir / "metrics.json").read_text())
    assert metrics["files"]["report_html"] == HTML_REPORT_FILE and metrics["files"]["report"] == "report.md"
    html = (out_dir / HTML_REPORT_FILE).read_text(encoding="utf-8")
    assert (out_dir / "report.md").is_file()
    assert html.count('<details class="cards">') == 2 and html.count("<article class=\"card") == 12
    assert html.count('<img src="data:image/png;base64,') == len(metrics["figures"])


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory):
    """A headless Chromium (the system's) with a new empty profile, through playwright."""
    binary = chromium_binary()
    if binary is None:
        if CI:
            pytest.fail("CI=true but no chromium binary: .ci/run installs it (apt-get install -y chromium)")
        pytest.skip("no chromium binary (apt-get install -y chromium); under CI=true this fails instead")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if CI:
            raise
        pytest.skip("the playwright package is missing: pip install -e '.[test]'")
    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=binary, headless=True,
            args=CHROMIUM_FLAGS, viewport={"width": 1280, "height": 1600},
        )
        yield context
        context.close()


def test_report_html_loads_in_chromium_without_errors_and_is_not_blank(browser_context, small_report):
    from PIL import Image

    page = browser_context.new_page()
    problems: list[str] = []
    requests: list[str] = []
    page.on("console", lambda message: problems.append(f"console {message.type}: {message.text}") if message.type in ("error", "warning") else None)
    page.on("pageerror", lambda error: problems.append(f"page error: {error}"))
    page.on("requestfailed", lambda request: problems.append(f"request failed: {request.url}"))
    page.on("request", lambda request: requests.append(request.url))
    page.goto(small_report.as_uri(), wait_until="load")
    assert page.title() == "psmkit run: small"
    # every figure decodes
    widths = page.evaluate("Array.from(document.images, image => image.complete ? image.naturalWidth : 0)")
    assert len(widths) == 1 + 2 * len(EXERCISES) and all(w > 0 for w in widths), widths
    # nothing but the file itself and its data URIs is loaded
    assert all(url.startswith(("file:", "data:")) for url in requests), requests
    # the cards are collapsed; opened, every curve is drawn
    assert page.evaluate("Array.from(document.querySelectorAll('details.cards')).every(d => !d.open)")
    first = Image.open(io.BytesIO(page.screenshot())).convert("RGB")
    page.evaluate("document.querySelectorAll('details.cards').forEach(d => d.open = true)")
    drawn = page.evaluate(
        "Array.from(document.querySelectorAll('svg.plot polyline'), line => line.getBBox().width)"
    )
    assert len(drawn) == 20 * len(GROUPS) and min(drawn) > 100, drawn[:5]
    assert page.locator("article.card").first.is_visible()
    assert problems == [], problems
    # not blank: many colours, and no single colour covers the whole page
    colours = first.getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 50
    assert max(count for count, _ in colours) < 0.9 * first.width * first.height
    page.close()
