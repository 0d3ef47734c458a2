"""Iteration-level batching (``decoding.RunningBatch``): answers join a batch between steps, leave it
at the step they end, and each is the answer its prompt gets decoded alone."""

import time

import pytest
import torch

from alphaspace.decoding import RunningBatch, Sampler
from alphaspace.policies import ModelPolicy
from train_helpers import episodes, tiny_checkpoint


@pytest.fixture(scope="module")
def policy(tmp_path_factory):
    return ModelPolicy(tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny"), max_new_tokens=1000)


def requests(policy, count, seed):
    batch = episodes(count, seed=seed)
    prompts = [policy.prompt_ids(scene, task) for scene, task in batch]
    grammars = [policy.grammar_for(scene, task) for scene, task in batch]
    return prompts, grammars


def alone(policy, prompt, grammar, limit):
    return policy.decoder.generate([prompt], [limit], policy.eos_ids, policy.pad_id, [grammar])[0]


def run_until_empty(running, arrivals):
    """Step ``running``, adding ``arrivals[step]`` (lists of (prompt, limit, grammar, sampler, name))
    before each step; every (name, ids, step it left at) in the order they left."""
    left, step = [], 0
    while len(running) or any(s >= step for s in arrivals):
        joining = arrivals.get(step, [])
        if joining:
            prompts, limits, grammars, samplers, names = zip(*joining, strict=True)
            running.add(prompts, limits, grammars, samplers, names)
        left += [(name, ids, step) for name, ids in running.step()]
        step += 1
        assert step < 2000
    return left


def test_answers_that_join_and_leave_between_steps_are_the_answers_decoded_alone(policy):
    prompts, grammars = requests(policy, 9, seed=11)
    limits = [60 + 37 * (k % 4) for k in range(9)]
    arrivals = {0: [], 3: [], 4: [], 17: []}
    for k, start in enumerate([0, 0, 3, 3, 3, 4, 17, 17, 17]):
        arrivals[start].append((prompts[k], limits[k], grammars[k], None, k))
    running = RunningBatch(policy.decoder, policy.eos_ids, policy.pad_id)
    left = run_until_empty(running, arrivals)
    assert sorted(name for name, _, _ in left) == list(range(9))
    for name, ids, _ in left:
        assert ids == alone(policy, prompts[name], grammars[name], limits[name]), name
    # an answer leaves at the step it ends: their steps differ, and the batch was never emptied for them
    assert len({step for _, _, step in left}) > 3
    assert len(running) == 0 and running.slots >= 3


def test_a_row_that_leaves_gives_its_place_and_the_batch_goes_on(policy):
    prompts, grammars = requests(policy, 6, seed=12)
    running = RunningBatch(policy.decoder, policy.eos_ids, policy.pad_id)
    running.add(prompts[:4], [5, 200, 9, 200], grammars[:4], [None] * 4, ["a", "b", "c", "d"])
    left = {}
    while len(running) == 4 or not left:
        left |= dict(running.step())
    assert set(left) == {"a"} and len(left["a"]) == 5
    running.add(prompts[4:], [200, 200], grammars[4:], [None, None], ["e", "f"])  # into the freed place
    running.drop(["b"])  # a client that went away
    assert sorted(running.requests) == ["c", "d", "e", "f"]
    left |= {name: ids for name, ids, _ in run_until_empty(running, {})}
    limits = {"c": 9, "d": 200, "e": 200, "f": 200}
    index = {"c": 2, "d": 3, "e": 4, "f": 5}
    for name, limit in limits.items():
        assert left[name] == alone(policy, prompts[index[name]], grammars[index[name]], limit), name


def test_a_sampled_answer_depends_on_its_seed_not_on_its_neighbours(policy):
    prompts, grammars = requests(policy, 4, seed=13)

    def sampled(neighbours):
        running = RunningBatch(policy.decoder, policy.eos_ids, policy.pad_id)
        running.add([prompts[0]], [120], [grammars[0]], [Sampler(0.8, seed=5)], ["x"])
        arrivals = {2: [(prompts[k], 120, grammars[k], None, k) for k in range(1, 1 + neighbours)]}
        return dict((name, ids) for name, ids, _ in run_until_empty(running, arrivals))["x"]

    assert sampled(0) == sampled(3)


def test_the_cache_grows_for_a_longer_answer_and_keeps_what_is_written(policy):
    prompts, grammars = requests(policy, 3, seed=14)
    running = RunningBatch(policy.decoder, policy.eos_ids, policy.pad_id)
    running.add([prompts[0]], [30], [grammars[0]], [None], [0])
    for _ in range(3):
        running.step()
    capacity = running.capacity
    running.add(prompts[1:], [200, 200], grammars[1:], [None, None], [1, 2])  # more rows, more columns
    assert running.capacity > capacity and running.slots >= 3
    left = dict((name, ids) for name, ids, _ in run_until_empty(running, {}))
    assert left[0] == alone(policy, prompts[0], grammars[0], 30)
    assert left[1] == alone(policy, prompts[1], grammars[1], 200)


def test_rows_with_their_own_columns_give_the_logits_of_a_lone_forward_pass(policy):
    """``_forward_rows`` against the Hugging Face model on each row alone, prompt then a feed."""
    decoder = policy.decoder
    prompts, _ = requests(policy, 3, seed=15)
    generator = torch.Generator().manual_seed(0)
    feeds = [torch.randint(0, 200, (w,), generator=generator).tolist() for w in (1, 4, 7)]
    decoder._rotary(1024)
    running = RunningBatch(decoder, policy.eos_ids, policy.pad_id)
    running.add(prompts, [50] * 3, [None] * 3, [None] * 3, [0, 1, 2])
    select = torch.arange(sum(len(f) for f in feeds))
    lengths = [len(p) for p in prompts]
    with torch.inference_mode():
        got = decoder._forward_rows(feeds, lengths, [(k[:3], v[:3]) for k, v in running.keys], select)
        offset = 0
        for prompt, feed in zip(prompts, feeds, strict=True):
            every = policy.model(input_ids=torch.tensor([prompt + feed])).logits[0]
            torch.testing.assert_close(got[offset : offset + len(feed)], every[len(prompt) :], atol=1e-5, rtol=1e-5)
            offset += len(feed)


def test_the_server_batcher_starts_a_late_request_at_the_next_step_and_answers_it_first(policy):
    from alphaspace.serve.batcher import Batcher, Job

    prompts, grammars = requests(policy, 3, seed=16)
    batcher = Batcher(policy, max_batch=8, max_wait_ms=0)
    try:
        long = batcher.submit(Job(prompts[0], grammars[0], 600))
        while sum(batcher.sizes.values()) < 3:  # the long answer is decoding
            time.sleep(0.01)
        short = batcher.submit(Job(prompts[1], grammars[1], 12))
        assert len(short.result(timeout=120)) == 12
        assert not long.done()  # the short answer did not wait for the long one, nor the long one end
        assert batcher.sizes[2] > 0  # they were decoded side by side
        assert long.result(timeout=300) == alone(policy, prompts[0], grammars[0], 600)
        assert short.result() == alone(policy, prompts[1], grammars[1], 12)
        assert batcher.pending == 0
    finally:
        batcher.close()


def test_a_request_whose_client_went_away_leaves_the_batch_and_the_rest_go_on(policy):
    from concurrent.futures import CancelledError

    from alphaspace.serve.batcher import Batcher, Job

    prompts, grammars = requests(policy, 2, seed=17)
    batcher = Batcher(policy, max_batch=8, max_wait_ms=0)
    try:
        gone, kept = Job(prompts[0], grammars[0], 600), Job(prompts[1], grammars[1], 300)
        batcher.submit(gone)
        batcher.submit(kept)
        while sum(batcher.sizes.values()) < 3:
            time.sleep(0.01)
        gone.abandon()
        with pytest.raises(CancelledError):
            gone.future.result(timeout=120)
        assert kept.future.result(timeout=300) == alone(policy, prompts[1], grammars[1], 300)
        assert batcher.pending == 0
    finally:
        batcher.close()
