import json
import random

from alphaspace.cli import main
from alphaspace.plot import save_directions, save_scenes
from alphaspace.tasks import sample_episode
from alphaspace.world import get_profile


def test_scene_picture(tmp_path):
    rng = random.Random(0)
    episodes = [sample_episode(rng, kind, get_profile("default")) for kind in ("place", "stack", "move")]
    path = save_scenes(episodes, tmp_path / "scenes.png", columns=2)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob(".*partial*"))
    assert save_directions(tmp_path / "directions.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_runs_end_to_end(tmp_path, capsys):
    """The main job at toy scale: a few hundred samples, seconds of training, two episodes per suite."""
    out = tmp_path / "run"
    (out / "model" / "checkpoint-5").mkdir(parents=True)  # a previous run's: replaced, not resumed
    code = main(
        ["demo", "--out", str(out), "--samples", "300", "--train-steps", "4", "--episodes", "2", "--workers", "1"]
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "wrote 300 samples" in printed and "no violations" in printed
    assert "replacing the previous run's model" in printed and not (out / "model" / "checkpoint-5").exists()
    assert "trained 4 steps" in printed
    assert "| standard-900 | tiny (trained here) | kinematic |" in printed
    assert "| eb-spatial-24 | tiny (trained here) | physics |" in printed
    assert "| eb-spatial-24 | oracle | physics | 2/2 (100.0%) |" in printed
    runs = json.loads((out / "results.json").read_text())["runs"]
    suites = ["eb-spatial-24", "eb-spatial-48", "standard-900", "spatial-600", "eb-subset-24", "refuse-300"]
    suites += ["sort-300", "wipe-300"]
    assert [r["summary"]["suite"] for r in runs] == [*suites, "disturbed-300", "eb-spatial-24", "eb-spatial-24"]
    assert [r["summary"]["policy"] for r in runs] == ["tiny (trained here)"] * 9 + ["oracle", "random"]
    assert [r["summary"]["loop"] for r in runs] == ["open"] * 8 + ["closed", "open", "open"]
    assert "| disturbed-300 | tiny (trained here) | kinematic (closed loop) |" in printed
    assert (
        "| refuse-300 | tiny (trained here) | kinematic |" in printed
        and "## Refusals: refuse-300" in (out / "report.md").read_text()
    )
    for name in ("scenes.png", "success.png", "success.gif", "failure.gif"):
        assert (out / name).stat().st_size > 1000, name
    assert "not EB-Manipulation" in (out / "report.md").read_text()


def test_the_demo_finds_its_config_outside_a_checkout(tmp_path):
    """The configs ship with the package: found from any folder, and every one is in the wheel's data."""
    import fnmatch
    import subprocess
    import sys
    import tomllib
    from pathlib import Path

    code = "from alphaspace.demo import default_config; print(default_config())"
    found = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True)
    path = Path(found.stdout.strip())
    assert path.is_file() and path.name == "cpu-tiny.yaml" and path.parent.parent.name == "alphaspace"
    package = path.parent.parent
    patterns = tomllib.loads((package.parent.parent / "pyproject.toml").read_text())["tool"]["setuptools"]
    shipped = patterns["package-data"]["alphaspace"]
    configs = [p.relative_to(package).as_posix() for p in (package / "configs").rglob("*.yaml")]
    assert configs and all(any(fnmatch.fnmatch(c, pattern) for pattern in shipped) for c in configs)
