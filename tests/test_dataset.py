import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from alphaspace import dataset
from alphaspace.dataset import GenerateConfig, generate, load, make_sample, read_info, task_counts
from alphaspace.errors import DatasetError
from alphaspace.tasks.refusals import CONTAINER_WORDS
from alphaspace.world import REFUSAL_REASONS


def _rows(path: Path) -> list[dict]:
    rows = []
    for file in sorted((path / "data").glob("*.parquet")):
        rows.extend(pq.read_table(file).to_pylist())
    return rows


def test_same_seed_same_rows_for_any_worker_count(tmp_path):
    config = GenerateConfig(samples=240, shard_size=50, encoding="compact", seed=11)
    one = generate(config, tmp_path / "one", workers=1, progress=False)
    two = generate(config, tmp_path / "two", workers=2, progress=False)
    files_one = sorted(p.name for p in (tmp_path / "one" / "data").iterdir())
    assert files_one == sorted(p.name for p in (tmp_path / "two" / "data").iterdir())
    assert _rows(tmp_path / "one") == _rows(tmp_path / "two")
    assert one.stats.to_dict() == two.stats.to_dict()
    other = generate(
        GenerateConfig(samples=240, shard_size=50, encoding="compact", seed=12), tmp_path / "three", progress=False
    )
    assert _rows(tmp_path / "three") != _rows(tmp_path / "one")
    assert other.stats.samples == 240


def test_mix_counts_are_exact():
    assert task_counts(260_000, dataset.PAPER_MIX) == dataset.PAPER_MIX
    assert task_counts(13, dataset.PAPER_MIX) == {"place": 5, "stack": 6, "move": 2}
    assert sum(task_counts(1001, {"place": 1, "stack": 1, "move": 1}).values()) == 1001


def test_columns_card_and_splits(tmp_path):
    config = GenerateConfig(samples=300, shard_size=100, seed=3, validation_fraction=0.1, test_fraction=0.1)
    summary = generate(config, tmp_path / "ds", progress=False)
    assert "300 samples" in summary.describe()
    rows = _rows(tmp_path / "ds")
    assert len(rows) == 300
    row = rows[0]
    for column in ("Source_Obj", "Target_Obj", "Thinking", "Object", "instruction", "solution", "Conversation"):
        assert column in row
    assert [m["role"] for m in row["Conversation"]] == ["user", "assistant"]
    assert "<desk>" in row["Conversation"][0]["content"]
    assert len(row["solution"]) == 7 and all(len(step) == 7 for step in row["solution"])
    assert {r["task_kind"] for r in rows} == {"place", "stack", "move", "refusal"}
    refusal = next(r for r in rows if r["refusal"])  # a request to refuse: no steps, its reason named
    assert (refusal["solution"] == [] and refusal["Conversation"][1]["content"].endswith(refusal["refusal"])) or (
        "Candidate: " in refusal["Conversation"][1]["content"]
    )
    info = read_info(tmp_path / "ds")
    assert info["config"]["encoding"] == "desk" and info["stats"]["samples"] == 300
    assert sum(info["stats"]["splits"].values()) == 300 and info["stats"]["splits"]["validation"] > 10
    card = (tmp_path / "ds" / "README.md").read_text()
    assert "path: data/train-*.parquet" in card and "## Task mix" in card and "## Heights" in card
    splits = load(tmp_path / "ds")
    assert set(splits) == {"train", "validation", "test"}
    assert sum(len(s) for s in splits.values()) == 300
    scenes = {split: {r["scene"] for r in splits[split]} for split in splits}
    assert not scenes["train"] & scenes["test"] and not scenes["train"] & scenes["validation"]
    move = next(r for r in rows if r["task_kind"] == "move")
    assert json.loads(move["Target_Obj"]) == json.loads(move["task"])["target_cell"]


def test_sample_depends_only_on_seed_and_index():
    config = GenerateConfig(seed=5)
    assert make_sample(config, 17, "place") == make_sample(config, 17, "place")
    assert make_sample(config, 17, "place")["seed"] != make_sample(config, 18, "place")["seed"]


def test_refuses_to_overwrite_and_bad_config(tmp_path):
    config = GenerateConfig(samples=10, shard_size=10)
    generate(config, tmp_path / "ds", progress=False)
    with pytest.raises(DatasetError, match="already exists; pass --overwrite"):
        generate(config, tmp_path / "ds", progress=False)
    generate(GenerateConfig(samples=12, shard_size=10), tmp_path / "ds", overwrite=True, progress=False)
    assert read_info(tmp_path / "ds")["stats"]["samples"] == 12
    for bad, message in [
        (GenerateConfig(mix={"throw": 1}), "--mix needs"),
        (GenerateConfig(unique_fraction=2), r"--unique-fraction must be in \[0, 1\], got 2"),
        (GenerateConfig(nonce_fraction=-0.1), r"--nonce-fraction must be in \[0, 1\], got -0.1"),
        (GenerateConfig(encoding="json"), "--encoding must be one of desk, compact"),
        (GenerateConfig(samples=0), "--samples must be at least 1"),
    ]:
        with pytest.raises(DatasetError, match=message):
            bad.check()
    with pytest.raises(DatasetError, match="not a complete alphaspace dataset"):
        read_info(tmp_path)


@pytest.mark.parametrize("workers", [1, 2])
def test_interrupted_run_leaves_no_dataset(tmp_path, workers):
    out = tmp_path / "big"
    command = [sys.executable, "-m", "alphaspace.cli", "generate", "--out", str(out), "--samples", "200000"]
    command += ["--shard-size", "500", "--workers", str(workers)]
    process = subprocess.Popen(command, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    deadline = time.time() + 120
    while not any(tmp_path.glob(".big.partial-*/data/*.parquet")) and time.time() < deadline:
        assert process.poll() is None, "generate stopped before writing a shard"
        time.sleep(0.2)
    assert any(tmp_path.glob(".big.partial-*/data/*.parquet")), "no shard was written in time"
    process.send_signal(signal.SIGINT)
    process.wait(timeout=60)
    assert process.returncode != 0
    assert not out.exists()
    assert not list(tmp_path.glob(".big.*"))  # cleaned up on the way out
    os.kill(os.getpid(), 0)


def test_a_failed_overwrite_keeps_the_old_dataset(tmp_path, monkeypatch):
    """A failure between ``--overwrite``'s two renames (old out of the way, new into place) puts the
    old dataset back."""
    out = tmp_path / "data"
    generate(GenerateConfig(samples=6, seed=1), out, workers=1, progress=False)
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real_replace, calls = os.replace, []

    def replace(source, destination):
        if Path(destination).suffix == ".parquet":  # a shard taking its name inside the new dataset
            return real_replace(source, destination)
        calls.append((Path(source).name, Path(destination).name))
        if len(calls) == 2:  # the new dataset into place
            raise OSError("disk full")
        real_replace(source, destination)

    monkeypatch.setattr(dataset.os, "replace", replace)
    with pytest.raises(OSError, match="disk full"):
        generate(GenerateConfig(samples=6, seed=2), out, workers=1, overwrite=True, progress=False)
    monkeypatch.undo()
    assert calls[0][0] == "data" and calls[1][1] == "data"
    assert {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]  # no partial or old folder left


def test_push_to_hub_uploads_the_folder(tmp_path, monkeypatch):
    import huggingface_hub

    calls = []

    class FakeApi:
        def upload_folder(self, **kwargs):
            calls.append(kwargs)

    monkeypatch.setattr(huggingface_hub, "HfApi", FakeApi)
    generate(GenerateConfig(samples=5, shard_size=5), tmp_path / "ds", progress=False)
    dataset.push_to_hub(tmp_path / "ds", "someone/alphaspace")
    assert calls == [{"repo_id": "someone/alphaspace", "folder_path": str(tmp_path / "ds"), "repo_type": "dataset"}]
    with pytest.raises(DatasetError):
        dataset.push_to_hub(tmp_path, "someone/alphaspace")


def test_a_sample_that_cannot_be_built_is_reported(tmp_path, monkeypatch):
    from alphaspace.errors import ConstraintError

    real = dataset.make_sample

    def flaky(config, index, kind):
        if index == 3:
            raise ConstraintError("could not place 7 objects")
        return real(config, index, kind)

    monkeypatch.setattr(dataset, "make_sample", flaky)
    summary = generate(GenerateConfig(samples=10, shard_size=10), tmp_path / "ds", workers=1, progress=False)
    assert summary.stats.samples == 9
    assert "failed: sample 3" in summary.describe() and "could not place" in summary.describe()
    assert read_info(tmp_path / "ds")["stats"]["failed_samples"] == 1


def test_no_held_out_family_reaches_any_split(tmp_path):
    """The instruction families that only paraphrase-900 uses never appear in a dataset."""
    import pyarrow.parquet as pq

    from alphaspace.tasks.language import held_out_parts, is_held_out, kind_frames

    config = GenerateConfig(
        samples=1500,
        encoding="compact",
        shard_size=500,
        validation_fraction=0.2,
        test_fraction=0.2,
        natural_fraction=0.2,
    )
    generate(config, tmp_path / "data", workers=2, progress=False)
    rows = [r for f in sorted((tmp_path / "data" / "data").glob("*.parquet")) for r in pq.read_table(f).to_pylist()]
    assert len(rows) == 1500 and {r["task_kind"] for r in rows} == {"place", "stack", "move", "refusal"}
    assert not any(is_held_out(r["family"]) for r in rows)
    # Requests to refuse: a small share, every reason, and no held-out word for a container either.
    refusals = [r for r in rows if r["refusal"]]
    assert 0.02 < len(refusals) / len(rows) < 0.09 and {r["refusal"] for r in refusals} == set(REFUSAL_REASONS)
    held_words = set(CONTAINER_WORDS[1])
    assert not any(held_words & set(re.findall(r"[a-z]+", r["instruction"].lower())) for r in refusals)
    parts = {part for r in rows for part in r["family"].split("/")[1:]}
    assert not parts & held_out_parts() and len(parts) > 20
    # Made-up verbs stand in for a frame's verbs, never for a held-out wording's.
    nonce = [r for r in rows if r["family"].endswith("/nonce")]
    assert 0.15 < len(nonce) / len(rows) < 0.35
    held = held_out_parts()
    words = {(f in held, w) for kind in kind_frames().values() for f, t in kind.items() for w in t.split()}
    held_only = {w for held, w in words if held} - {w for held, w in words if not held}
    assert {"grab", "take", "pile", "balance"} <= held_only
    assert not any(held_only & set(r["instruction"].lower().split()) for r in nonce)
    assert 0.2 < sum(r["relative"] for r in rows) / len(rows) < 0.7
    # A share is worded as people write, in training families only (none of natural-900's words).
    from alphaspace.tasks.language import HELD_OUT_POST, POST_PREPOSITIONS, RELATION_SYNONYMS, is_natural

    natural = [r for r in rows if is_natural(r["family"])]
    assert 0.12 < len(natural) / len(rows) < 0.3
    styles = {part.split("-")[0] for r in natural for part in r["family"].split("/")[2:]}
    assert {"bare", "post", "syn"} <= styles
    held_words = {w for _, held in RELATION_SYNONYMS.values() for w in held} | {"belongs", "ought", "see", "there"}
    held_words |= {POST_PREPOSITIONS[p] for p in HELD_OUT_POST}
    assert not any(f" {w} " in f" {r['instruction'].lower()} " for r in rows for w in held_words)


def test_a_fifth_of_the_samples_is_worded_naturally_by_default_and_none_with_the_share_off():
    """--natural-fraction is 0.2 by default; at 0 no sample is worded naturally."""
    from alphaspace.tasks.language import is_natural

    for share, low, high in ((GenerateConfig.natural_fraction, 0.12, 0.28), (0.0, 0.0, 0.0)):
        config = GenerateConfig(samples=300, encoding="compact", natural_fraction=share)
        rows = [make_sample(config, index, ("place", "stack", "move")[index % 3]) for index in range(300)]
        natural = sum(is_natural(row["family"]) for row in rows) / len(rows)
        assert low <= natural <= high
