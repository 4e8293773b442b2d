"""Mission animations: ``optsample animate`` and the studies' ``output.animation``."""

from __future__ import annotations

import shutil

import pytest
from PIL import Image

from optsample.cli import main
from optsample.study import load_study, run_study

# a mission plus drawing frames: ~15 s of CPU together
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A tiny Problem 1 study (one start, 3 steps) with its log and its animation."""
    out = tmp_path_factory.mktemp("anim")
    study = load_study("problem1_table72", [
        "mission.steps=3", "starts=[[70.0, 70.0]]", "monte_carlo.seeds=1", "baselines.static=false",
        "baselines.lawnmower=false", "output.figures=false", "output.animation=true"])
    run_study(study, out, workers=1)
    return out


def _frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def test_study_writes_one_animation_per_start(results):
    """Oracle: the stated frame count, read back with Pillow: one frame per step when the mission
    has fewer steps (3) than the default 40 frames."""
    gifs = sorted(results.glob("animation_*.gif"))
    assert [g.name for g in gifs] == ["animation_greedy_70_70.gif"]
    assert _frames(gifs[0]) == 3


def test_cli_animate_writes_the_stated_frames(results, capsys):
    """Oracle: the frame count the command states equals the GIF's, read back with Pillow."""
    out = results / "two.gif"
    assert main(["animate", str(results), "--run", "0", "--out", str(out), "--frames", "2"]) == 0
    said = capsys.readouterr().out
    assert "(2 frames, pillow)" in said and "log_greedy_70_70.npz" in said
    assert _frames(out) == 2


def test_cli_animate_bad_input(results, tmp_path, capsys):
    """Property: bad input exits 2 with one line naming the argument."""
    assert main(["animate", str(results), "--run", "5"]) == 2
    assert "--run" in capsys.readouterr().err
    assert main(["animate", str(tmp_path)]) == 2
    assert "no mission logs" in capsys.readouterr().err
    assert main(["animate", str(results), "--out", str(tmp_path / "x.png")]) == 2
    assert ".gif or .mp4" in capsys.readouterr().err
    if shutil.which("ffmpeg") is None:
        assert main(["animate", str(results), "--out", str(tmp_path / "x.mp4")]) == 2
        assert "ffmpeg" in capsys.readouterr().err
