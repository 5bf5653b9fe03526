"""``python -m prediflow.report <sweep dir>`` renders the sweep's Optuna study.

Tiny synthetic studies in a tmp sqlite file (or journal file), no training: an α/depth study
(objective vs α per depth, importances, best trial), one with fewer than 2 complete trials,
and a two-objective SwiftDiff-like study (Pareto front). ``optimization_results.yaml`` is
written by the sweeper plugin's own ``write_results``, so the format read is the one written.
"""

from __future__ import annotations

import math
from pathlib import Path

import optuna
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
from omegaconf import OmegaConf
from optuna.distributions import CategoricalDistribution, FloatDistribution
from optuna.trial import TrialState, create_trial

from hydra_plugins.prediflow_optuna_sweeper._study import write_results
from prediflow.report.__main__ import main
from prediflow.report.study import importances, param_figure, pareto_figure
from prediflow.report.study_source import StudyError, find_study, load_study

ALPHA, DEPTH = "optim.alpha_scale", "size.refiner.depth"
AD_SPACE = {
    ALPHA: FloatDistribution(0.1, 10.0, log=True),
    DEPTH: CategoricalDistribution((1, 3, 5, 7)),
}
SD_SPACE = {
    "size.swiftdiff.depth": CategoricalDistribution((1, 2, 4)),
    "predictor.train.lr": FloatDistribution(1e-4, 3e-3, log=True),
}


@pytest.fixture(autouse=True)
def _quiet_optuna() -> None:
    optuna.logging.set_verbosity(optuna.logging.WARNING)


def _ade(alpha: float, depth: int) -> float:
    """A bowl in log α with its minimum at α = 1, shallower for deeper nets."""
    return 0.15 + 0.02 * abs(math.log10(alpha)) + 0.002 * depth


def _alpha_depth(storage: str, sweep: Path, n: int = 12, failed: int = 0) -> optuna.Study:
    study = optuna.create_study(study_name="prediflow_alpha_depth", storage=storage)
    for i in range(n):
        alpha, depth = 10 ** (-1 + 2 * ((i * 0.37) % 1.0)), (1, 3, 5, 7)[i % 4]
        params = {ALPHA: alpha, DEPTH: depth}
        study.add_trial(
            create_trial(params=params, distributions=AD_SPACE, value=_ade(alpha, depth))
        )
    for _ in range(failed):
        params = {ALPHA: 1.0, DEPTH: 3}
        study.add_trial(create_trial(params=params, distributions=AD_SPACE, state=TrialState.FAIL))
    settings = {"storage": storage, "objectives": "val/ade_median"}
    write_results(study, settings, sweep)
    return study


def _outside(fig) -> None:
    """Every legend's box lies outside every axes' box."""
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert legends
    for legend in legends:
        box = legend.get_window_extent(r)
        assert not any(box.overlaps(ax.get_window_extent(r)) for ax in fig.axes)


def test_alpha_depth_study_report(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    storage = f"sqlite:///{tmp_path / 'optuna.db'}"
    sweep = tmp_path / "sweep"
    study = _alpha_depth(storage, sweep)
    assert (sweep / "optimization_results.yaml").is_file()
    # No metrics.json (the trials' job folders are not here): the study alone is rendered.
    assert main([str(sweep), "--out", str(tmp_path / "report")]) == 0
    md = (tmp_path / "report" / "study.md").read_text()
    assert (tmp_path / "report" / "study.png").read_bytes()[:4] == b"\x89PNG"
    best = study.best_trial
    assert "### Best trial" in md and f"| {best.number} | {best.params[ALPHA]:.4g} |" in md
    assert "### Parameter importances" in md and f"| {ALPHA} |" in md
    assert md.count("\n| ") >= 1 + 1 + 2 + 12  # best, importances, every trial (+ headers)
    assert "## Optuna study `prediflow_alpha_depth`" in capsys.readouterr().out

    source = find_study(sweep)
    assert source.study_name == "prediflow_alpha_depth" and source.objectives == ["val/ade_median"]
    fig = param_figure(load_study(source), source.objectives)
    ax, ax_imp = fig.axes
    assert len(fig.axes) == 2 and ax.get_xscale() == "log"
    lines = {
        line.get_label(): line for line in ax.get_lines() if not line.get_label().startswith("_")
    }
    per_depth = [k for k in lines if k.startswith("depth = ")]
    assert per_depth == [f"depth = {d}" for d in (1, 3, 5, 7)]
    pairs = {(to_rgba(lines[k].get_color()), lines[k].get_linestyle()) for k in per_depth}
    assert len(pairs) == 4  # distinct colour + line style per depth
    assert sum(len(lines[k].get_xdata()) for k in per_depth) == 12
    assert any(k.startswith(f"best: trial {best.number}") for k in lines)
    assert len(ax_imp.patches) == 2  # one importance bar per parameter
    shares, note = importances(study)
    assert set(shares) == {ALPHA, DEPTH} and math.isclose(sum(shares.values()), 1.0)
    assert shares[ALPHA] > shares[DEPTH] and note is None
    _outside(fig)


def test_fewer_than_two_complete_trials_are_handled(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'optuna.db'}"
    study = _alpha_depth(storage, tmp_path / "sweep", n=1, failed=2)
    shares, note = importances(study)
    assert shares is None and "at least 2 complete trials (the study has 1)" in note
    fig = param_figure(study, ["val/ade_median"])
    assert len(fig.axes) == 2 and not fig.axes[1].axison  # the note instead of bars
    assert "least 2 complete" in " ".join(t.get_text() for t in fig.axes[1].texts).replace(
        "\n", " "
    )
    assert main([str(tmp_path / "sweep"), "--no-plot"]) == 0
    md = (tmp_path / "sweep" / "study.md").read_text()
    assert "1 complete, 2 fail" in md and "at least 2 complete trials" in md

    empty = optuna.create_study(study_name="empty", storage=storage)
    assert param_figure(empty) is None and importances(empty)[0] is None


def test_swiftdiff_pareto_front(tmp_path: Path) -> None:
    storage = f"sqlite:///{tmp_path / 'optuna.db'}"
    study = optuna.create_study(
        study_name="swiftdiff_student", storage=storage, directions=["minimize", "minimize"]
    )
    for i in range(10):
        depth, lr = (1, 2, 4)[i % 3], 10 ** (-4 + 1.4 * ((i * 0.61) % 1.0))
        values = [0.3 - 0.02 * depth + 0.01 * ((i * 0.37) % 1.0), 0.002 * depth + 0.0001 * i]
        params = {"size.swiftdiff.depth": depth, "predictor.train.lr": lr}
        study.add_trial(create_trial(params=params, distributions=SD_SPACE, values=values))
    sweep = tmp_path / "sweep"
    write_results(
        study, {"storage": storage, "objectives": ["val/ade_median", "timing/predictor_s"]}, sweep
    )
    assert main([str(sweep)]) == 0
    assert (sweep / "pareto.png").is_file() and not (sweep / "study.png").exists()
    md = (sweep / "study.md").read_text()
    front = study.best_trials
    assert f"### Pareto front ({len(front)} of 10 complete trials)" in md
    assert "timing/predictor_s (ms)" in md  # the time in milliseconds

    fig = pareto_figure(study, ["val/ade_median", "timing/predictor_s"])
    assert len(fig.axes) == 1
    (ax,) = fig.axes
    line = next(li for li in ax.get_lines() if li.get_label().startswith("Pareto front"))
    assert sorted(line.get_xdata()) == sorted(t.values[0] for t in front)
    assert sorted(line.get_ydata()) == pytest.approx(sorted(1e3 * t.values[1] for t in front))
    assert "median ADE" in ax.get_xlabel() and "(ms)" in ax.get_ylabel()
    _outside(fig)


def test_storage_from_the_sweeps_hydra_config_and_journal_files(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    cache.mkdir()
    study = _alpha_depth(f"sqlite:///{cache / 'optuna.db'}", tmp_path / "elsewhere", n=3)
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    # What Hydra's launchers save in the sweep dir: the config, interpolations unresolved.
    multirun = {
        "paths": {"cache_dir": str(cache), "output_dir": "${hydra:runtime.output_dir}"},
        "hydra": {
            "sweeper": {
                "storage": "sqlite:///${paths.cache_dir}/optuna.db",
                "study_name": "prediflow_alpha_depth",
            }
        },
    }
    OmegaConf.save(OmegaConf.create(multirun), sweep / "multirun.yaml")
    assert find_study(sweep) is None  # no results file, no options: no study
    source = find_study(sweep, study_name="prediflow_alpha_depth")
    assert source.storage == f"sqlite:///{cache}/optuna.db"
    assert load_study(source).best_trial.number == study.best_trial.number

    journal = tmp_path / "journal" / "optuna.log"
    journal.parent.mkdir()
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    js = optuna.create_study(
        study_name="j", storage=JournalStorage(JournalFileBackend(str(journal)))
    )
    js.add_trial(
        create_trial(params={ALPHA: 1.0}, distributions={ALPHA: AD_SPACE[ALPHA]}, value=0.2)
    )
    args = ["--study-storage", f"journal://{journal}", "--study-name", "j", "--no-plot"]
    assert main([str(tmp_path / "nothing_here"), "--out", str(tmp_path / "r"), *args]) == 0
    assert "| 0 | 1 | 0.2 |" in (tmp_path / "r" / "study.md").read_text()


def test_missing_storage_or_study_is_an_error(tmp_path: Path) -> None:
    missing = tmp_path / "missing.db"
    args = ["--study-storage", f"sqlite:///{missing}", "--study-name", "x"]
    assert main([str(tmp_path), *args]) == 2
    assert not missing.exists()  # nothing created for a mistyped path
    storage = f"sqlite:///{tmp_path / 'optuna.db'}"
    _alpha_depth(storage, tmp_path / "sweep", n=2)
    with pytest.raises(StudyError, match="has no study 'nope' .*prediflow_alpha_depth"):
        load_study(find_study(tmp_path / "sweep", study_name="nope"))
    results = tmp_path / "memory" / "optimization_results.yaml"
    results.parent.mkdir()
    OmegaConf.save(
        OmegaConf.create({"name": "optuna", "study_name": "s", "storage": None}), results
    )
    with pytest.raises(StudyError, match="keeps it in memory"):
        find_study(results.parent)
    assert main([str(results.parent)]) == 2
