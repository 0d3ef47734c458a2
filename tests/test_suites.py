import json

import pytest

from alphaspace.dataset import GenerateConfig, make_sample
from alphaspace.errors import SuiteError
from alphaspace.evaluation.suites import (
    REFUSAL_SUITES,
    SUITE_BIT,
    SUITES,
    build_suite,
    load_suite,
    suite_path,
    write_suite,
)
from alphaspace.planner import plan, refuse
from alphaspace.tasks import profile_violations
from alphaspace.tasks.kinds import get_kind
from alphaspace.tasks.pick_place import plan_violations
from alphaspace.world import get_profile


@pytest.mark.parametrize("name", list(SUITES))
def test_committed_suite_matches_its_seeds(name):
    loaded = load_suite(name)
    assert not loaded.errors
    rebuilt = build_suite(name)
    assert [e.to_dict() for e in loaded.episodes] == [e.to_dict() for e in rebuilt]
    counts = {}
    for episode in loaded.episodes:
        assert episode.seed & SUITE_BIT  # disjoint from the 63-bit dataset seeds
        kind = getattr(episode.task, "kind", "") or "place"  # a request to refuse may have none
        assert profile_violations(episode.scene, kind, get_profile(episode.scene.profile)) == []
        if name in REFUSAL_SUITES:  # counted by reason, and every one refused for it
            counts[episode.task.reason] = counts.get(episode.task.reason, 0) + 1
            assert refuse(episode.scene, episode.task).reason == episode.task.reason
            continue
        counts[episode.task.kind] = counts.get(episode.task.kind, 0) + 1
        # the pick and place's rules, and a wipe's own (its plan is no pick and place)
        check = get_kind("wipe").violations if episode.task.kind == "wipe" else plan_violations
        assert check(episode.scene, episode.task, plan(episode.scene, episode.task)) == []
    assert counts == SUITES[name]


def test_suite_seeds_never_meet_training_seeds():
    row = make_sample(GenerateConfig(seed=0), 0, "place")
    assert row["seed"] < SUITE_BIT


def test_hard_suite_is_hard():
    episodes = load_suite("hard").episodes
    assert all(8 <= len(e.scene.objects) <= 10 for e in episodes)
    shared_shape = sum(len({o.shape for o in e.scene.objects}) < len(e.scene.objects) - 2 for e in episodes)
    assert shared_shape == len(episodes)
    assert all(max(o.height for o in e.scene.objects) >= 25 for e in episodes)
    profile = get_profile("hard")

    def at_edge(o):
        low, high = profile.position_range(o.shape)
        return low in (o.x, o.y) or high in (o.x, o.y)

    edge = sum(any(at_edge(o) for o in e.scene.objects) for e in episodes)
    assert edge == len(episodes)


def test_unique_suite():
    for episode in load_suite("unique").episodes:
        shapes = [o.shape for o in episode.scene.objects if not o.is_container]
        assert len(shapes) == len(set(shapes))


def test_malformed_lines_are_reported_and_skipped(tmp_path):
    lines = suite_path("eb-subset-24").read_text().splitlines()
    broken = json.loads(lines[1])
    broken["scene"]["objects"][0]["color"] = "pink"
    text = "\n".join([lines[0], json.dumps(broken), "{not json", lines[2]]) + "\n"
    (tmp_path / "custom.jsonl").write_text(text)
    loaded = load_suite(tmp_path / "custom.jsonl")
    assert len(loaded.episodes) == 2 and len(loaded.errors) == 2
    assert "line 2" in loaded.errors[0] and "unknown colour 'pink'" in loaded.errors[0]
    with pytest.raises(SuiteError, match="no suite 'nope'"):
        load_suite("nope")
    assert write_suite("eb-subset-24", tmp_path / "copy.jsonl").read_text() == suite_path("eb-subset-24").read_text()


def test_paraphrase_suite_rewords_standard_900_from_held_out_families_only():
    from alphaspace.tasks.language import is_held_out

    standard, paraphrase = load_suite("standard-900").episodes, load_suite("paraphrase-900").episodes
    assert len(paraphrase) == len(standard)
    for old, new in zip(standard, paraphrase, strict=True):
        assert new.scene == old.scene and (new.task.kind, new.task.source, new.task.target) == (
            old.task.kind,
            old.task.source,
            old.task.target,
        )
        assert new.task.target_cell == old.task.target_cell
        assert is_held_out(new.task.family) and not is_held_out(old.task.family)


def test_spatial_suites_name_objects_relatively():
    for episode in load_suite("spatial-600").episodes:
        assert episode.task.source_ref is not None or episode.task.target_ref is not None
    for episode in load_suite("eb-spatial-24").episodes:
        relations = (episode.task.source_ref.relation, episode.task.target_ref.relation)
        assert set(relations) <= {"left", "right", "front", "rear"} and len(episode.scene.objects) == 4
