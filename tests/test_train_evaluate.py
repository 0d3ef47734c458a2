"""The exact-plan figure: held-out rows read back with their plans, and answers scored per field."""

import pytest

from alphaspace import planner, tokens
from alphaspace.dataset import GenerateConfig, generate
from alphaspace.train.evaluate import FIELDS, held_out_samples, plan_accuracy


class _Answers:
    """The oracle's answer, with the yaw of step 7 changed in every third, and nonsense in every fifth."""

    batch_size = 4

    def answer_batch(self, episodes):
        answers = []
        for k, (scene, task) in enumerate(episodes, start=len(getattr(self, "seen", []))):
            text = tokens.encode_answer(planner.plan(scene, task))
            if k % 5 == 4:
                text = "no plan"
            elif k % 3 == 2:
                head, _, last = text.rpartition("Step 7: ")
                values = last.split(", ")
                values[5] = str((int(values[5]) + 1) % 121)
                text = head + "Step 7: " + ", ".join(values)
            answers.append(text)
        self.seen = [*getattr(self, "seen", []), *episodes]
        return answers


def test_plan_accuracy_counts_exact_plans_and_fields(tmp_path):
    generate(GenerateConfig(samples=200, test_fraction=0.2, seed=3), tmp_path / "ds", workers=1, progress=False)
    samples = held_out_samples(tmp_path / "ds", "test", limit=15)
    assert len(samples) == 15
    for sample in samples[:3]:  # the rows' plans are the oracle's for their scene and task
        assert planner.plan(sample["scene"], sample["task"]).to_lists() == sample["solution"]
    accuracy = plan_accuracy(_Answers(), samples, progress=False)
    nonsense = [k for k in range(15) if k % 5 == 4]
    changed = [k for k in range(15) if k % 5 != 4 and k % 3 == 2]
    result = accuracy.to_dict()
    assert result["samples"] == 15 and result["parsed"] == pytest.approx(12 / 15)
    assert result["exact_plan"] == pytest.approx((15 - len(nonsense) - len(changed)) / 15)
    cells = 15 * 7
    assert result["fields"]["yaw"] == pytest.approx((12 * 7 - len(changed)) / cells)
    assert all(result["fields"][name] == pytest.approx(12 * 7 / cells) for name in FIELDS if name != "yaw")
    assert sum(total for _, total in accuracy.by_kind.values()) == 15
    assert "exact plans" in accuracy.describe()
