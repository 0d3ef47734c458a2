import random

from alphaspace.cli import main
from alphaspace.plot import save_scenes
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile


def test_scene_picture(tmp_path):
    rng = random.Random(0)
    episodes = [sample_episode(rng, kind, get_profile("default")) for kind in ("place", "stack", "move")]
    path = save_scenes(episodes, tmp_path / "scenes.png", columns=2)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*partial*"))


def test_demo_runs_end_to_end(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path / "run"), "--samples", "200", "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "wrote 200 samples" in printed and "no violations" in printed and "--- answer ---" in printed
    assert (tmp_path / "run" / "scenes.png").stat().st_size > 10_000
    assert (tmp_path / "run" / "dataset" / "dataset_info.json").exists()
