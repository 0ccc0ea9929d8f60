"""A tiny real sweep of the main job through the Hydra joblib launcher, then `psmkit summarize`."""

from __future__ import annotations

import csv
import json

from psmkit.cli import main


def test_joblib_sweep_over_cut_points_runs_in_parallel_and_summarizes(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    arguments = [
        "run", "-m", "experiment=quick", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
        "model.n_cut_points=4,6", "evaluator=dtw", "experiment.reproduction=null",
        "experiment.figures=false", "experiment.evaluation.baselines=[]", "experiment.save_models=false",
        f"hydra.sweep.dir={sweep.as_posix()}",
    ]
    assert main(arguments) == 0
    jobs = sorted(p.name for p in sweep.iterdir() if p.is_dir())
    assert jobs == ["0", "1"]
    cut_points = [json.loads((sweep / job / "metrics.json").read_text())["components"]["model"]["n_cut_points"] for job in jobs]
    assert cut_points == [4, 6]
    capsys.readouterr()
    assert main(["summarize", str(sweep)]) == 0
    out = capsys.readouterr().out
    assert "2 runs" in out and "model.n_cut_points=4" in out
    with (sweep / "summary.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["run"] for r in rows] == ["0", "1"]
    assert all(0.5 < float(r["mean_auroc"]) <= 1.0 for r in rows)
    assert (sweep / "summary.png").stat().st_size > 1000
