import json

import pytest

from alphaspace.cli import main
from alphaspace.errors import CheckpointError, DatasetError, PolicyError
from alphaspace.evaluation.plots import success_chart
from alphaspace.evaluation.runner import evaluate, make_policy, markdown_table, write_results
from alphaspace.evaluation.suites import LoadedSuite, load_suite, suite_path


def _small_suite(count=3):
    suite = load_suite("eb-subset-24")
    return LoadedSuite(suite.name, suite.episodes[:count], [])


class Nonsense:
    name = "nonsense"

    def answer_batch(self, episodes):
        return ["Step 1: I am not sure." for _ in episodes]


def test_physics_results_do_not_depend_on_workers():
    suite = _small_suite(2)
    one = evaluate(suite, make_policy("oracle"), "physics", workers=1, progress=False)
    two = evaluate(suite, make_policy("oracle"), "physics", workers=2, progress=False)
    assert one.episodes == two.episodes
    assert one.successes == 2
    summary = one.summary()
    assert summary["by_kind"]["place"] == {"successes": 2, "episodes": 2, "rate": 1.0}


def test_failures_are_counted_by_reason(tmp_path):
    suite = _small_suite(2)
    random_run = evaluate(suite, make_policy("random"), "physics", workers=1, progress=False)
    assert random_run.successes == 0 and all(e["plan"] for e in random_run.episodes)
    nonsense = evaluate(suite, Nonsense(), "physics", workers=1, progress=False)
    assert nonsense.summary()["format_error_rate"] == 1.0
    assert all(e["reason"].startswith("format: ") for e in nonsense.episodes)
    table = markdown_table([random_run, nonsense])
    assert "| eb-subset-24 | random | physics | 0/2 (0.0%) |" in table and "100.0%" in table
    path = write_results([random_run, nonsense], tmp_path / "run")
    saved = json.loads(path.read_text())
    assert [r["summary"]["policy"] for r in saved["runs"]] == ["random", "nonsense"]
    assert "| suite |" in (tmp_path / "run" / "report.md").read_text()
    assert "not EB-Manipulation" in (tmp_path / "run" / "report.md").read_text()


def test_eval_command_reports_lost_lines(tmp_path, capsys):
    lines = suite_path("eb-subset-24").read_text().splitlines()[:2]
    (tmp_path / "mini.jsonl").write_text("\n".join([*lines, "{broken"]) + "\n")
    out = tmp_path / "run"
    assert (
        main(
            ["eval", "--suite", str(tmp_path / "mini.jsonl"), "--policy", "oracle", "--workers", "1", "--out", str(out)]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "2/2 (100.0%)" in printed and "lost: mini.jsonl line 3" in printed
    summary = json.loads((out / "results.json").read_text())["runs"][0]["summary"]
    assert summary["suite_lines_lost"] == 1
    assert main(["eval", "--suite", "eb-subset-24", "--policy", "model", "--checkpoint", str(tmp_path / "none")]) == 2
    assert "needs --checkpoint DIR that exists" in capsys.readouterr().err


def test_policy_factory_errors(tmp_path):
    with pytest.raises(PolicyError, match="needs --model") as raised:
        make_policy("api")
    assert raised.value.kind == "setup" and not isinstance(raised.value, DatasetError)
    with pytest.raises(PolicyError, match="unknown policy"):
        make_policy("psychic")
    with pytest.raises(CheckpointError, match="needs --checkpoint DIR that exists"):
        make_policy("model", checkpoint=tmp_path / "none")


def test_success_chart(tmp_path):
    path = success_chart([("oracle", 100.0), ("random", 0.0)], tmp_path / "chart.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_kinematic_judge_agrees_on_the_oracle_and_random():
    suite = _small_suite(4)
    oracle = evaluate(suite, make_policy("oracle"), "kinematic", workers=1, progress=False)
    assert oracle.successes == 4 and oracle.judge == "kinematic"
    assert evaluate(suite, make_policy("random"), "kinematic", workers=1, progress=False).successes == 0
    with pytest.raises(ValueError, match="judge must be one of physics, kinematic"):
        evaluate(suite, make_policy("oracle"), "dreams", progress=False)
