"""``python -m prediflow.viz``: pictures of a trained tiny model, and the report's links (#20)."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import pytest
from PIL import Image

from prediflow.report.__main__ import main as report_main
from prediflow.viz.__main__ import main as viz_main
from prediflow.viz.windows import check_windows, pick_windows, resolve_model_file
from tests.conftest import compose_cfg, tiny_overrides


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory, cache_dir: Path) -> Path:
    """A run folder of ``train.py experiment=tiny``: checkpoints/prediflow.pt and metrics.json."""
    from prediflow.tasks.train import run

    out = tmp_path_factory.mktemp("viz_run")
    run(compose_cfg("train", tiny_overrides(out, cache_dir)))
    assert (out / "checkpoints" / "prediflow.pt").is_file() and (out / "metrics.json").is_file()
    return out


def _nonempty_image(path: Path) -> Image.Image:
    assert path.is_file() and path.stat().st_size > 1000, path
    image = Image.open(path)
    assert image.size[0] > 100 and image.size[1] > 100
    return image


def test_two_chosen_windows_give_pngs_and_gifs(run_dir: Path, cache_dir: Path) -> None:
    args = [str(run_dir), "--cache-dir", str(cache_dir), "--windows", "0,3", "--gif"]
    assert viz_main([*args, "--gif-every", "30", "--samples", "3"]) == 0
    pngs = sorted((run_dir / "viz").glob("*.png"))
    gifs = sorted((run_dir / "viz").glob("*.gif"))
    assert [p.name[:7] for p in pngs] == ["test_w0", "test_w0"] and len(gifs) == 2
    assert {p.stem for p in pngs} == {g.stem for g in gifs}
    assert pngs[0].name.startswith("test_w0000") and pngs[1].name.startswith("test_w0003")
    for png in pngs:
        _nonempty_image(png)
    for gif in gifs:
        assert getattr(_nonempty_image(gif), "n_frames", 1) > 1


def test_default_windows_are_representative(run_dir: Path, cache_dir: Path, tmp_path) -> None:
    model_file = run_dir / "checkpoints" / "prediflow.pt"
    args = [str(model_file), "--cache-dir", str(cache_dir), "--out", str(tmp_path)]
    assert viz_main([*args, "--frames", "2"]) == 0
    pngs = sorted(tmp_path.glob("*.png"))
    assert len(pngs) == 2
    # The tiny test split has a robot-to-human hand-over but no avoidance: one hand-over, then
    # an evenly spaced window.
    assert sum("handover" in p.name for p in pngs) == 1
    for png in pngs:
        _nonempty_image(png)


def test_bad_input_is_a_clear_error(run_dir: Path, cache_dir: Path, tmp_path, caplog) -> None:
    caplog.set_level(logging.ERROR, logger="prediflow.viz")
    args = [str(run_dir), "--cache-dir", str(cache_dir), "--out", str(tmp_path)]
    assert viz_main([*args, "--windows", "1", "99"]) == 2
    assert "window 99 is out of range: the test split has 12 windows (indices 0 to 11)" in (
        caplog.text
    )
    assert viz_main([str(tmp_path / "nowhere"), "--cache-dir", str(cache_dir)]) == 2
    assert "no such run directory or model file" in caplog.text
    assert viz_main([*args, "--windows", "x"]) == 2
    assert "window indices are integers" in caplog.text
    assert not list(tmp_path.glob("*.png"))


def test_comparison_figure_of_two_models(run_dir: Path, cache_dir: Path, tmp_path) -> None:
    model_file = run_dir / "checkpoints" / "prediflow.pt"
    args = [str(run_dir), str(model_file), "--cache-dir", str(cache_dir), "--out", str(tmp_path)]
    png = tmp_path / "docs" / "fig5.png"
    figure = ["--figure", str(png), "--windows", "1", "--frames", "2", "--samples", "2"]
    assert viz_main([*args, *figure]) == 0
    # rows: SwiftDiff alone, then each model (here the same one twice), 2 frames each
    image = _nonempty_image(png)
    assert image.size[1] > image.size[0]
    assert viz_main(args) == 2  # several models only side by side in the figure


def test_report_links_the_pictures(run_dir: Path, cache_dir: Path, tmp_path) -> None:
    viz = run_dir / "viz"
    if not list(viz.glob("*.png")):  # this test alone: draw one window
        assert viz_main([str(run_dir), "--cache-dir", str(cache_dir), "--windows", "2"]) == 0
    out = tmp_path / "report"
    assert report_main([str(run_dir), "--out", str(out), "--format", "md", "--no-plot"]) == 0
    text = (out / "tables.md").read_text()
    section = text[text.index("### Pictures") :]
    links = re.findall(r"\]\(([^)]+)\)", section)
    assert links and all(link.endswith((".png", ".gif")) for link in links)
    assert {(out / link).resolve() for link in links} == {
        p.resolve() for p in viz.glob("*") if p.suffix in (".png", ".gif")
    }


def test_report_without_pictures_has_no_section(tmp_path) -> None:
    from tests.helpers import CFG, bmw, write_run

    write_run(tmp_path, "flow", CFG, bmw(((0.2,) * 3,) * 4))
    assert report_main([str(tmp_path), "--format", "md", "--no-plot"]) == 0
    assert "Pictures" not in (tmp_path / "tables.md").read_text()


def test_pick_windows() -> None:
    groups = ["idle", "avoid", "handover_h2r", "avoid", "avoid", "handover_h2r", "wait"]
    # handover_r2h is preferred but absent: the middle handover_h2r, then the middle avoid.
    assert pick_windows(groups, len(groups)) == [5, 3]
    assert pick_windows(groups, len(groups), count=3) == [5, 3, 1]  # then the first third
    assert pick_windows(None, 10) == [2, 7]  # the centres of two halves
    assert pick_windows(None, 10, count=4) == [1, 3, 6, 8]
    assert pick_windows(["wait"] * 3, 3, count=5) == [0, 1, 2]
    with pytest.raises(ValueError, match="no windows"):
        pick_windows(None, 0)


def test_check_windows_and_resolve(tmp_path) -> None:
    assert check_windows([3, 1, 3], 5, "test") == [3, 1]
    with pytest.raises(ValueError, match=r"window -1 is out of range: the val split has 5"):
        check_windows([-1], 5, "val")
    (tmp_path / "run" / "checkpoints").mkdir(parents=True)
    model = tmp_path / "run" / "checkpoints" / "prediflow.pt"
    model.write_bytes(b"")
    assert resolve_model_file(tmp_path / "run") == (model, tmp_path / "run")
    assert resolve_model_file(model) == (model, tmp_path / "run")
    with pytest.raises(FileNotFoundError, match="holds no model file"):
        resolve_model_file(tmp_path)
