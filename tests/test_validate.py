import json
import random

import pyarrow.parquet as pq
import pytest

from alphaspace.dataset import GenerateConfig, generate, kind_schedule, make_sample
from alphaspace.errors import DatasetError
from alphaspace.validate import check_row, validate_path, write_published


def test_our_datasets_validate_clean(tmp_path):
    for encoding in ("desk", "compact"):
        generate(GenerateConfig(samples=150, shard_size=50, encoding=encoding), tmp_path / encoding, progress=False)
        report = validate_path(tmp_path / encoding, workers=2)
        assert report.ok and report.rows == 150, report.describe()


def test_validate_finds_corruption(tmp_path):
    generate(GenerateConfig(samples=60, shard_size=60, encoding="compact"), tmp_path / "ds", progress=False)
    file = next((tmp_path / "ds" / "data").glob("train-*.parquet"))
    table = pq.read_table(file)
    rows = table.to_pylist()
    rows[0]["solution"][4][2] = 2  # carry the object through everything
    rows[1]["Conversation"][1]["content"] = "Step 1: nonsense"
    scene = json.loads(rows[2]["scene"])
    scene["objects"][1]["x"] = scene["objects"][0]["x"]
    scene["objects"][1]["y"] = scene["objects"][0]["y"]
    rows[2]["scene"] = json.dumps(scene)
    rows[3]["scene"] = "{broken"
    pq.write_table(table.from_pylist(rows, schema=table.schema), file)
    report = validate_path(tmp_path / "ds", workers=1)
    assert not report.ok
    assert report.violations["solution-mismatch"] == 1
    assert report.violations["parse"] == 1
    assert report.violations["spacing"] >= 1 and report.violations["prompt-mismatch"] >= 1
    assert report.violations["malformed-row"] == 1
    assert report.rows == 60
    text = report.describe()
    assert "parse: 1 rows" in text and "line 1: a step must be a [...] list" in text


def test_published_rules_break_physics(tmp_path):
    config = GenerateConfig(samples=400, profile="paper", heights="published", seed=2, refusal_fraction=0)
    rows = [make_sample(config, i, kind) for i, kind in enumerate(kind_schedule(config))]
    write_published(rows, tmp_path / "published.jsonl")
    report = validate_path(tmp_path / "published.jsonl")
    assert report.rows == 400
    share = report.violations["transport-below-release"] / report.rows
    assert 0.1 < share < 0.35  # the published data carries about a fifth of its objects too low
    assert report.violations["grasp-height"] > 300  # grasping at Z 0 presses the fingers on the table
    assert "solution-mismatch" not in report.violations
    ours = GenerateConfig(samples=100, profile="paper", seed=2)
    oracle_rows = [make_sample(ours, i, kind) for i, kind in enumerate(kind_schedule(ours))]
    write_published(oracle_rows, tmp_path / "oracle.json.jsonl")
    assert validate_path(tmp_path / "oracle.json.jsonl").rows_breaking_physics == 0


def test_published_formats_and_bad_rows(tmp_path):
    config = GenerateConfig(samples=5, profile="paper")
    rows = [make_sample(config, i, kind) for i, kind in enumerate(kind_schedule(config))]
    columns = ("Source_Obj", "Target_Obj", "Thinking", "Object", "instruction", "solution")
    published = [{c: row[c] for c in columns} for row in rows]
    bad = dict(published[0], Object=json.dumps([{"pink-cube": [1, 2, 3]}]))
    out_of_range = dict(published[1], solution=[[0, 0, 200, 0, 60, 90, 1]] * 7)
    (tmp_path / "rows.json").write_text(json.dumps([*published, bad, out_of_range]))
    report = validate_path(tmp_path / "rows.json")
    assert report.rows == 7
    assert report.violations["malformed-row"] == 1 and "unknown colour 'pink'" in report.examples["malformed-row"][0]
    assert report.violations["out-of-range"] == 1
    (tmp_path / "rows.jsonl").write_text(json.dumps(published[0]) + "\n{not json\n")
    report = validate_path(tmp_path / "rows.jsonl")
    assert report.rows == 2 and report.violations["malformed-row"] == 1
    with pytest.raises(DatasetError, match="does not exist"):
        validate_path(tmp_path / "missing")
    with pytest.raises(DatasetError, match="expected a dataset folder"):
        (tmp_path / "x.csv").write_text("")
        validate_path(tmp_path / "x.csv")


def test_check_row_on_a_good_row():
    row = make_sample(GenerateConfig(), 0, "stack")
    assert check_row(row) == []


def test_published_parquet(tmp_path):
    import pyarrow as pa

    config = GenerateConfig(samples=20, profile="paper", heights="published")
    rows = [make_sample(config, i, kind) for i, kind in enumerate(kind_schedule(config))]
    columns = ("Source_Obj", "Target_Obj", "Thinking", "Object", "instruction", "solution")
    pq.write_table(pa.Table.from_pylist([{c: r[c] for c in columns} for r in rows]), tmp_path / "published.parquet")
    report = validate_path(tmp_path / "published.parquet", limit=15)
    assert report.rows == 15 and report.rows_breaking_physics == 15


def test_split_overlap_and_row_count_are_found_alike_by_any_worker_count(tmp_path):
    config = GenerateConfig(samples=300, shard_size=60, validation_fraction=0.1, test_fraction=0.1, seed=4)
    generate(config, tmp_path / "ds", workers=1, progress=False)
    clean = [validate_path(tmp_path / "ds", workers=w).to_dict() for w in (1, 2)]
    assert clean[0] == clean[1] and clean[0]["rows"] == 300 and not clean[0]["violations"]
    data = tmp_path / "ds" / "data"
    train_file = sorted(data.glob("train-*.parquet"))[0]
    validation_file = sorted(data.glob("validation-*.parquet"))[0]
    train = pq.read_table(train_file)
    leaked = train.to_pylist()[:2]  # two training scenes copied into validation, one row dropped from train
    validation = pq.read_table(validation_file)
    rows = validation.to_pylist()
    for k, row in enumerate(leaked):
        rows[k] = {**rows[k], **{c: row[c] for c in ("scene", "task", "Conversation", "solution", "Object")}}
    pq.write_table(validation.from_pylist(rows, schema=validation.schema), validation_file)
    pq.write_table(train.slice(1), train_file)
    reports = [validate_path(tmp_path / "ds", workers=w) for w in (1, 2)]
    assert reports[0].to_dict() == reports[1].to_dict()
    report = reports[0]
    assert report.violations["split-overlap"] == 1  # the first leaked row's train copy was dropped
    assert report.violations["row-count"] == 1 and report.rows == 299
    assert "records 300 samples, the files hold 299" in report.describe()


def test_the_published_layout_is_read_as_the_published_generator_writes_it(tmp_path):
    """Rows written by our code in the published layout: token-keyed one-entry Source_Obj /
    Target_Obj lists, "color-shape" Object keys, and moves onto another object's position."""
    from alphaspace.planner import published_plan
    from alphaspace.tasks import Task
    from alphaspace.validate import published_reference, published_row, published_scene, published_task
    from alphaspace.world import Scene, SceneObject

    # One row from the format facts: a cyan star at [25, 62], height 9, is <|6-15|><|local-1-2|>.
    scene = Scene((SceneObject("cyan", "star", 25, 62, 9), SceneObject("violet", "container", 70, 20, 6)))
    assert published_reference(scene.objects[0]) == [{"<|cyan|><|star|>": ["<|6-15|><|local-1-2|>", 9]}]
    row = {
        "Source_Obj": json.dumps(published_reference(scene.objects[0])),
        "Target_Obj": json.dumps(published_reference(scene.objects[1])),
        "Object": json.dumps([{"cyan-star": [25, 62, 9]}, {"violet-container": [70, 20, 6]}]),
        "instruction": "Pick up the cyan star and place it into the violet container",
    }
    assert published_scene(row["Object"]) == Scene(scene.objects, "paper")
    task = published_task(published_scene(row["Object"]), row)
    assert (task.kind, task.source, task.target) == ("place", 0, 1)

    config = GenerateConfig(samples=60, profile="paper", heights="published", seed=5, refusal_fraction=0)
    rows = [published_row(make_sample(config, i, kind)) for i, kind in enumerate(kind_schedule(config))]
    # A move as the published generator makes one: onto another object's position, x, y and height.
    move = next(make_sample(config, i, "move") for i in range(100))
    moved = Scene.from_json(move["scene"])
    source, other = 0, 1
    point = (moved.objects[other].x, moved.objects[other].y)
    onto = Task("move", source, target_cell=point)
    rng = random.Random(0)
    rows.append(
        {
            **published_row(move),
            "Source_Obj": published_reference(moved.objects[source]),
            "Target_Obj": published_reference(moved.objects[other]),
            "instruction": f"Move the {moved.objects[source].name} to [{point[0]}, {point[1]}, "
            f"{moved.objects[other].height}]",
            "solution": published_plan(moved, onto, rng).to_lists(),
            "Conversation": None,
        }
    )
    path = tmp_path / "published.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    first = json.loads(path.read_text().splitlines()[0])
    assert next(iter(first["Source_Obj"][0])).startswith("<|") and "-" in next(iter(first["Object"][0]))
    report = validate_path(path)
    assert report.rows == 61 and "malformed-row" not in report.violations, report.describe()
    assert report.violations["move-target-occupied"] == 1
    assert report.violations["grasp-height"] > 40  # the published rules grasp at Z 0
    assert "move-target-occupied: 1 rows" in report.describe()
