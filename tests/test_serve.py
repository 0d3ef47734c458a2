"""``alphaspace serve``: the server runs in-process (uvicorn in a thread) and is driven with the real
``openai`` client and plain HTTP; the SIGTERM test runs ``alphaspace serve`` as a process."""

from __future__ import annotations

import http.client
import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from alphaspace import tokens
from alphaspace.errors import RequestError
from alphaspace.policies import ChatAPIPolicy, ModelPolicy
from alphaspace.serve import ServeSettings, create_app, eb
from alphaspace.serve.engines import Completion
from alphaspace.tasks import Impossible, sample_episode, sample_spatial_episode
from alphaspace.world import SORTER, Refusal, get_profile
from train_helpers import episodes, tiny_checkpoint

MAX_NEW_TOKENS = 1000  # the steps and a reasoning: an untrained model fills its budget


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    # A context that holds a prompt and the whole budget, so the server cuts no answer short.
    return tiny_checkpoint(tmp_path_factory.mktemp("model") / "tiny", max_position_embeddings=2048)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class Threaded:
    """An ASGI app on uvicorn in a thread of this process."""

    def __init__(self, app) -> None:
        import uvicorn

        self.port = free_port()
        self.app = app
        config = uvicorn.Config(self.app, host="127.0.0.1", port=self.port, log_level="error", lifespan="on")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            assert time.monotonic() < deadline, "the server did not start"
            time.sleep(0.05)
        self.base = f"http://127.0.0.1:{self.port}"

    def request(self, method: str, path: str, body: object = None, headers: dict | None = None) -> tuple[int, dict]:
        connection = http.client.HTTPConnection("127.0.0.1", self.port, timeout=120)
        data = body if isinstance(body, bytes) or body is None else json.dumps(body).encode()
        connection.request(method, path, data, {"Content-Type": "application/json", **(headers or {})})
        response = connection.getresponse()
        payload = response.read()
        connection.close()
        return response.status, json.loads(payload) if payload else {}

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=30)


class Running(Threaded):
    """``alphaspace serve``'s app for ``policy`` (or ``engine``) in a thread of this process."""

    def __init__(self, policy: ModelPolicy | None, settings: ServeSettings, engine: object = None) -> None:
        super().__init__(create_app(policy, settings, engine))


class OracleEngine:
    """The oracle behind the server, as a model that always answers right would: the plan of the
    task the instruction asks (``tasks.parse_instruction``), the refusal of a request registered as
    ``Impossible``, and ``unsupported`` for an instruction it cannot read. It tests what the servers
    make of a plan or a refusal; the model's own decoding is tested on the tiny model."""

    encoding = "compact"

    def __init__(self) -> None:
        self.impossible: dict[str, Impossible] = {}

    async def complete(self, prompt, scene, instruction, **_) -> Completion:
        from alphaspace import planner
        from alphaspace.errors import TaskError
        from alphaspace.tasks import parse_instruction

        request = self.impossible.get(instruction)
        if request is not None:
            answer = planner.refuse(scene, request)
        else:
            try:
                answer = planner.plan(scene, parse_instruction(scene, instruction))
            except TaskError:
                answer = planner.refuse(scene, Impossible("", "unsupported", instruction))
        return Completion(tokens.encode_answer(answer), 0, 0, "stop")

    def close(self) -> None:
        pass


@pytest.fixture(scope="module")
def oracle():
    engine = OracleEngine()
    running = Running(None, ServeSettings(model_name="tiny"), engine)
    yield running, engine
    running.stop()


@pytest.fixture(scope="module")
def policy(checkpoint):
    # One policy for every server of this module: they run one at a time (the others stand idle).
    return ModelPolicy(checkpoint, max_new_tokens=MAX_NEW_TOKENS)


@pytest.fixture(scope="module")
def server(policy):
    running = Running(policy, ServeSettings(model_name="tiny"))
    yield running
    running.stop()


def client(server):
    from openai import OpenAI

    return OpenAI(base_url=f"{server.base}/v1", api_key="unused", max_retries=0)


def test_the_api_policy_through_the_server_gives_the_model_policys_answers(server, policy):
    """``--policy api --prompt-style model`` against our server: the same answers as ``--policy model``,
    whatever the server batched together."""
    batch = episodes(6, seed=21)
    local = policy.answer_batch(batch)
    api = ChatAPIPolicy("tiny", api_base=f"{server.base}/v1", encoding="compact", prompt_style="model", concurrency=3)
    assert api.answer_batch(batch) == local
    assert [m.id for m in client(server).models.list().data] == ["tiny"]


def test_chat_policy_style_sends_format_instructions_and_the_model_style_does_not():
    scene, task = episodes(1)[0]
    chat = ChatAPIPolicy("m", api_base="http://127.0.0.1:9/v1", encoding="compact")
    model = ChatAPIPolicy("m", api_base="http://127.0.0.1:9/v1", encoding="compact", prompt_style="model")
    assert [m["role"] for m in chat.messages(scene, task)] == ["system", "user"]
    assert model.messages(scene, task) == [
        {"role": "user", "content": tokens.encode_prompt(scene, task.instruction, "compact")}
    ]


def test_streaming_gives_the_same_text_and_a_client_leaving_mid_stream_harms_nothing(server):
    scene, task = episodes(1, seed=4)[0]
    messages = [{"role": "user", "content": tokens.encode_prompt(scene, task.instruction, "compact")}]
    whole = client(server).chat.completions.create(model="tiny", messages=messages, temperature=0)
    stream = client(server).chat.completions.create(model="tiny", messages=messages, temperature=0, stream=True)
    chunks = list(stream)
    assert "".join(c.choices[0].delta.content or "" for c in chunks) == whole.choices[0].message.content
    assert chunks[-1].choices[0].finish_reason == whole.choices[0].finish_reason
    # A client that reads the first bytes of a stream and hangs up.
    connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
    body = json.dumps({"messages": messages, "stream": True}).encode()
    connection.request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
    response = connection.getresponse()
    assert response.status == 200 and response.read(20)
    connection.sock.shutdown(socket.SHUT_RDWR)
    connection.close()
    assert server.request("GET", "/health") == (200, {"status": "healthy"})
    again = client(server).chat.completions.create(model="tiny", messages=messages, temperature=0)
    assert again.choices[0].message.content == whole.choices[0].message.content


def test_sampling_follows_its_seed_and_stays_in_the_grammar(server):
    scene, task = episodes(1, seed=8)[0]
    messages = [{"role": "user", "content": tokens.encode_prompt(scene, task.instruction, "compact")}]

    def sample(seed):
        reply = client(server).chat.completions.create(model="tiny", messages=messages, temperature=1.5, seed=seed)
        return reply.choices[0].message.content

    first, second = sample(1), sample(2)
    assert sample(1) == first
    assert first != second
    for answer in (first, second):  # a plan of seven steps, or a refusal: what the grammar allows
        reply = tokens.parse_reply(answer)
        assert isinstance(reply, Refusal) or len(reply.actions) == tokens.STEP_COUNT


def test_eb_manipulation_text_gets_eb_json_in_ebs_bins(oracle):
    server, _ = oracle
    scene, task = sample_spatial_episode(random.Random(3), "place", get_profile("default"), eb_wording=True)
    named = {
        f"object {i + 1} ({o.color} {o.shape})": [o.x, o.y, 15 + o.height / 2] for i, o in enumerate(scene.objects)
    }
    text = f"{task.instruction}\n{named}"
    reply = client(server).chat.completions.create(model="tiny", messages=[{"role": "user", "content": text}])
    answer = json.loads(reply.choices[0].message.content)  # EB reads the answer with json.loads
    assert {"reasoning_and_reflection", "language_plan", "executable_plan"} <= answer.keys()
    plan = answer["executable_plan"]
    assert len(plan) == tokens.STEP_COUNT and all(len(a) == 7 and all(isinstance(v, int) for v in a) for a in plan)
    assert all(a[2] >= eb.TABLE_BIN for a in plan)  # EB's Z bins start at the table top
    assert "Warning" not in answer["reasoning_and_reflection"]  # every object was named
    # A follow-up turn with EB's feedback: the instruction is read from it, the latest objects are used.
    feedback = (
        f"You are currently performing the task intended to {task.instruction.lower()} At this moment, you have "
        "completed executing 7 steps. Last action is valid. The current reward obtained is 0."
    )
    turns = [
        {"role": "user", "content": text},
        {"role": "assistant", "content": reply.choices[0].message.content},
        {"role": "user", "content": f"{feedback}\n{named}"},
    ]
    again = json.loads(client(server).chat.completions.create(model="tiny", messages=turns).choices[0].message.content)
    assert len(again["executable_plan"]) == tokens.STEP_COUNT
    assert "Replanned" in again["reasoning_and_reflection"]


def test_eb_observation_reading():
    scene, task = sample_spatial_episode(random.Random(5), "stack", get_profile("default"), eb_wording=True)
    named = {f"{o.color} {o.shape}": [o.x, o.y, eb.TABLE_BIN + o.height / 2] for o in scene.objects}
    observation = eb.read_eb_messages([{"role": "user", "content": f"Instruction: {task.instruction}\n{named}"}])
    assert observation.instruction == task.instruction
    assert observation.scene.objects == scene.objects  # names, cells and heights all survive the transform
    assert observation.warnings == ()
    # A key that names its colour and not its shape: the guess is said.
    half = {f"object {i + 1} ({o.color})": [o.x, o.y, eb.TABLE_BIN + o.height / 2] for i, o in enumerate(scene.objects)}
    guessed = eb.read_eb_messages([{"role": "user", "content": f"{task.instruction}\n{half}"}])
    assert [o.shape for o in guessed.scene.objects] == [eb.UNKNOWN_SHAPE] * 4
    assert any("names no shape" in w for w in guessed.warnings)
    assert [eb.read_name(k) for k in ("first star", "second triangular", "first container")] == [
        (None, "star"),
        (None, "triangular prism"),
        (None, "container"),
    ]  # EB's own names, where its form_obs_for_input keeps them
    assert eb.read_eb_messages([{"role": "user", "content": "hello"}]) is None
    with pytest.raises(RequestError, match="below EB's table top"):
        eb.read_eb_messages([{"role": "user", "content": "Stack it.\n{'red cube': [10, 10, 12]}"}])
    assert eb.to_eb_action([4, 5, 0, 0, 60, 90, 1]) == [4, 5, eb.TABLE_BIN, 0, 60, 90, 1]


def test_the_published_servers_api(oracle):
    server, _ = oracle
    assert server.request("GET", "/health") == (200, {"status": "healthy"})
    scene, task = sample_episode(random.Random(9), "place", get_profile("default"))
    objects = [{o.key: [o.x, o.y, eb.TABLE_BIN + o.height / 2]} for o in scene.objects]
    status, reply = server.request("POST", "/robot/task", {"instruction": task.instruction, "objects": objects})
    assert status == 200 and set(reply) == {"actions", "refusal", "raw_output"} and reply["refusal"] is None
    assert len(reply["actions"]) == tokens.STEP_COUNT and all(len(a) == 7 for a in reply["actions"])
    steps = tokens.parse_answer(reply["raw_output"]).actions
    assert [a[2] for a in reply["actions"]] == [eb.TABLE_BIN + s.z for s in steps]
    status, error = server.request("POST", "/robot/task", {"instruction": "Pick it up", "objects": "none"})
    assert status == 400 and isinstance(error["error"], str)


def test_two_objects_in_one_coarse_cell_are_both_kept():
    body = {
        "instruction": "Stack the red cube on the blue star",
        "objects": [{"red-cube": [40, 40, 18]}, {"blue-star": [42, 43, 18]}],
    }
    scene = eb.read_published(body).scene
    assert [o.name for o in scene.objects] == ["red cube", "blue star"]
    cells = [(o.cell.coarse_row, o.cell.coarse_col) for o in scene.objects]
    assert cells[0] == cells[1]
    grid = eb.read_published(body | {"z": "grid"}).scene
    assert [o.height for o in grid.objects] == [18, 18]


def test_plan_endpoint_checks_every_step(oracle):
    server, _ = oracle
    scene, task = sample_episode(random.Random(2), "stack", get_profile("default"))
    status, reply = server.request("POST", "/v1/plan", {"scene": scene.to_dict(), "instruction": task.instruction})
    assert status == 200
    assert len(reply["plan"]) == tokens.STEP_COUNT and len(reply["steps"]) == tokens.STEP_COUNT
    assert all(step["status"] in ("reached", "collided", "unreachable", "invalid") for step in reply["steps"])
    assert reply["task"]["kind"] == "stack" and isinstance(reply["success"], bool)
    status, free = server.request(
        "POST", "/v1/plan", {"scene": scene.to_dict(), "instruction": "do something nice with these"}
    )
    assert status == 200 and free["success"] is None and free["plan"] is None and free["steps"] == []
    assert free["refusal"]["reason"] == "unsupported" and "no task kind does this" in free["refusal"]["message"]


def _impossible(reason: str, seed: int):
    from alphaspace.tasks.refusals import sample_impossible

    return sample_impossible(random.Random(seed), get_profile("default"), reason)


def test_every_server_says_a_refusal_plainly(oracle):
    """``/v1/plan`` and ``/robot/task`` return the refusal as data, and EB's adapter an empty
    ``executable_plan`` with the reason in ``reasoning_and_reflection``, all with status 200."""
    server, engine = oracle
    scene, request = _impossible("ambiguous", 3)
    engine.impossible[request.instruction] = request
    status, reply = server.request("POST", "/v1/plan", {"scene": scene.to_dict(), "instruction": request.instruction})
    assert status == 200 and reply["plan"] is None and reply["steps"] == [] and reply["error"] is None
    refusal = reply["refusal"]
    assert refusal["reason"] == "ambiguous" and len(refusal["candidates"]) >= 2
    assert all(c["name"] in refusal["message"] for c in refusal["candidates"])  # so that one can ask again
    scene, request = _impossible("absent", 4)
    engine.impossible[request.instruction] = request
    objects = [{o.key: [o.x, o.y, eb.TABLE_BIN + o.height / 2]} for o in scene.objects]
    status, reply = server.request("POST", "/robot/task", {"instruction": request.instruction, "objects": objects})
    assert status == 200 and reply["actions"] == [] and reply["refusal"]["reason"] == "absent"
    assert request.phrase in reply["refusal"]["message"]
    scene, request = _impossible("not-graspable", 5)
    engine.impossible[request.instruction] = request
    named = {
        f"object {i + 1} ({o.color} {o.shape})": [o.x, o.y, 15 + o.height / 2] for i, o in enumerate(scene.objects)
    }
    reply = client(server).chat.completions.create(
        model="tiny", messages=[{"role": "user", "content": f"{request.instruction}\n{named}"}]
    )
    answer = json.loads(reply.choices[0].message.content)
    assert answer["executable_plan"] == []
    assert answer["reasoning_and_reflection"].startswith("Refused (not-graspable):")


@pytest.mark.parametrize(
    ("path", "body", "status", "words"),
    [
        ("/v1/chat/completions", b"{not json", 400, "not JSON"),
        ("/v1/chat/completions", {"model": "gpt-9", "messages": [{"role": "user", "content": "x"}]}, 404, "gpt-9"),
        ("/v1/chat/completions", {"messages": [{"role": "user", "content": "hello"}]}, 400, "no scene"),
        ("/v1/chat/completions", {"messages": []}, 400, "non-empty"),
        ("/v1/chat/completions", {"messages": [{"role": "user", "content": "<scene>\nbad\n</scene>"}]}, 400, "parse"),
        ("/v1/plan", {"scene": {"objects": [{"color": "plaid"}]}, "instruction": "go"}, 400, "lacks"),
        ("/v1/plan", {"scene": {"objects": []}, "instruction": "go"}, 400, "at least one"),
        ("/v1/plan", {"instruction": "go"}, 400, "scene"),
        (
            "/v1/chat/completions",
            {"messages": [{"role": "user", "content": "x"}], "temperature": 9},
            400,
            "temperature",
        ),
    ],
)
def test_bad_requests_get_a_4xx_that_says_why(server, path, body, status, words):
    got, reply = server.request("POST", path, body)
    assert got == status
    message = reply["error"]["message"] if path.startswith("/v1") else reply["error"]
    assert words in message
    assert server.request("GET", "/health")[0] == 200  # still up


def test_an_over_long_prompt_is_refused(server):
    scene, _ = episodes(1)[0]
    prompt = tokens.encode_prompt(scene, "put it there " * 800, "compact")
    status, reply = server.request("POST", "/v1/chat/completions", {"messages": [{"role": "user", "content": prompt}]})
    assert status == 400 and "context" in reply["error"]["message"]


def test_requests_arriving_together_are_batched_and_a_full_queue_answers_503(policy):
    running = Running(policy, ServeSettings(model_name="tiny", max_wait_ms=400, max_queue=3))
    try:
        batch = episodes(6, seed=3)
        bodies = [
            {"messages": [{"role": "user", "content": tokens.encode_prompt(s, t.instruction, "compact")}]}
            for s, t in batch
        ]
        with ThreadPoolExecutor(6) as pool:
            statuses = [s for s, _ in pool.map(lambda b: running.request("POST", "/v1/chat/completions", b), bodies)]
        assert sorted(statuses) == [200, 200, 200, 503, 503, 503]
        sizes = running.app.state.engine.batcher.sizes
        assert max(sizes) > 1  # the three that got in were decoded together
    finally:
        running.stop()


def test_an_api_key_is_required_when_set(policy):
    running = Running(policy, ServeSettings(api_key="sesame"))
    try:
        assert running.request("GET", "/v1/models")[0] == 401
        assert running.request("GET", "/v1/models", headers={"Authorization": "Bearer wrong"})[0] == 401
        assert running.request("GET", "/v1/models", headers={"Authorization": "Bearer sesame"})[0] == 200
        status, reply = running.request("POST", "/robot/task", {})
        assert status == 401 and isinstance(reply["error"], str)  # the published API's error shape
        assert running.request("GET", "/health")[0] == 200
    finally:
        running.stop()


def test_sigterm_drains_the_requests_in_flight(checkpoint):
    port = free_port()
    command = [sys.executable, "-m", "alphaspace.cli", "serve", "--checkpoint", str(checkpoint), "--port", str(port)]
    command += ["--max-new-tokens", str(MAX_NEW_TOKENS)]
    server = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=os.environ.copy())
    try:
        deadline = time.monotonic() + 120
        while True:
            assert time.monotonic() < deadline and server.poll() is None, "the server did not come up"
            try:
                connection = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
                connection.request("GET", "/health")
                if connection.getresponse().status == 200:
                    break
            except OSError:
                time.sleep(0.2)
        scene, task = episodes(1, seed=6)[0]
        prompt = tokens.encode_prompt(scene, task.instruction, "compact")
        body = json.dumps({"messages": [{"role": "user", "content": prompt}]})

        def ask(_: int) -> tuple[int, float]:
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            connection.request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
            response = connection.getresponse()
            answer = json.loads(response.read())["choices"][0]["message"]["content"]
            return response.status if tokens.parse_reply(answer) else 0, time.monotonic()

        with ThreadPoolExecutor(6) as pool:
            answers = pool.map(ask, range(6))
            # The six are read and decoding (an untrained model writes its whole budget); on a quiet
            # machine three answers took under 0.3 s, so the signal comes sooner.
            time.sleep(0.1)
            server.send_signal(signal.SIGTERM)
            signalled = time.monotonic()
            results = list(answers)
        assert [status for status, _ in results] == [200] * 6
        # At least one was still in flight at the signal (on a loaded machine the first may finish
        # within the 0.1 s), and every one was answered whole.
        assert any(answered > signalled for _, answered in results)
        # uvicorn drains, shuts the app down, then re-raises the signal: the process ends by SIGTERM.
        assert server.wait(timeout=60) in (0, -signal.SIGTERM)
        assert b"Traceback" not in server.stdout.read()
    finally:
        if server.poll() is None:
            server.kill()
            server.wait()


EB_REQUESTS = json.loads((Path(__file__).parent / "fixtures" / "eb_requests" / "requests.json").read_text())


@pytest.mark.parametrize("case", EB_REQUESTS, ids=[case["name"] for case in EB_REQUESTS])
def test_ebs_own_requests_are_read_as_its_planner_builds_them(case):
    """EB-Manipulation's requests as its planner builds them (tests/fixtures/eb_requests: n_shots 0
    and 4, with images, a second turn with chat_history off and on): the query's instruction and
    objects, never a worked example's; a second turn's executed steps and the turn its coordinates
    come from; images said to be unread."""
    from alphaspace.serve.app import read_messages

    expect = case["expect"]
    request = eb.read_eb_request(read_messages(case["messages"]))
    assert request.instruction == expect["instruction"]
    assert [entry[1:3] for entry in request.entries] == [(x, y) for x, y, _ in expect["objects"].values()]
    assert [entry[0] for entry in request.entries] == list(expect["objects"])  # the query's, not an example's
    assert (request.turn, request.turns) == (expect["turn"], expect.get("turns", 1))
    assert request.steps == expect.get("steps", 0)
    assert any("not read: this model reads the text alone" in w for w in request.warnings) == bool(expect["images"])
    if request.turns > 1:
        assert any("turn 2 gives no coordinates: the scene is the one turn 1 gave" in w for w in request.warnings)
        assert request.feedback.startswith("You are currently performing the task intended to")


def test_ebs_own_requests_are_answered_200_with_ebs_json(oracle):
    """Every request form of every family is answered 200 with EB's JSON (EB ends its whole run on an
    HTTP error); one that cannot be planned has an empty executable plan and the reason."""
    server, _ = oracle
    for case in EB_REQUESTS:
        status, reply = server.request("POST", "/v1/chat/completions", {"model": "tiny", "messages": case["messages"]})
        assert status == 200, (case["name"], reply)
        answer = json.loads(reply["choices"][0]["message"]["content"])
        assert isinstance(answer["executable_plan"], list) and answer["reasoning_and_reflection"], case["name"]
        if case["expect"]["family"] == "wipe":  # EB's wipe: the sponge by z, the left area by the word
            assert len(answer["executable_plan"]) == 7, case["name"]
            assert "is the sponge" in answer["reasoning_and_reflection"]
        if case["expect"]["family"] == "place":  # EB's base sorter scene, three stars: the word names no one
            assert answer["executable_plan"] == []
            assert "2 different objects of the 3 beside the sorter" in answer["reasoning_and_reflection"]


def _anonymous(scene):
    """``scene`` as EB writes it: ``'object N'`` keys, sorted by Y, a shape sorter at z 37 and the
    rest at 17."""
    order = sorted(range(len(scene.objects)), key=lambda k: scene.objects[k].y)
    entries = [
        (f"object {n + 1}", scene.objects[k].x, scene.objects[k].y, 37.0 if scene.objects[k].shape == SORTER else 17.0)
        for n, k in enumerate(order)
    ]
    return order, entries


def test_anonymous_objects_are_named_from_ebs_scene_structure_only_where_the_words_decide():
    """EB's anonymous objects in its spatial pick and stack scenes: where every split of the four
    into EB's roles that the direction words allow (its dominant-axis rule) names the same two, the
    roles are inferred, right every time; else no plan, with the reason (on scenes whose references
    hold by EB's rule: 44 of 300 picks and 49 of 300 stacks decided, all right, at seed 0)."""
    rng = random.Random(0)
    decided = undecided = 0
    while decided < 6 or undecided < 6:
        scene, task = sample_spatial_episode(
            rng, rng.choice(["place", "stack"]), get_profile("default"), eb_wording=True
        )
        order, entries = _anonymous(scene)
        truth = []
        for reference, index, exclude in (
            (task.source_ref, task.source, None),
            (task.target_ref, task.target, task.source),
        ):
            pair = tuple(order.index(k) for k in reference.candidates(scene, exclude))
            truth.append(eb._named(reference.relation, pair, entries) == order.index(index))
        if not all(truth):
            continue  # EB would not have drawn this scene: its words do not hold by EB's rule
        names, note = eb.infer_roles(task.instruction, entries)
        if names:
            decided += 1
            observation = eb.observe(eb.EBRequest(task.instruction, tuple(entries)))
            source = next(
                k for k, o in enumerate(observation.scene.objects) if note.split(" is the ")[0].endswith(entries[k][0])
            )
            assert (
                order[source] == task.source and "the only choice the direction words leave" in observation.warnings[-1]
            )
        else:
            undecided += 1
            assert "into EB's roles fits the direction words" in note
            with pytest.raises(RequestError, match="the objects are anonymous"):
                eb.observe(eb.EBRequest(task.instruction, tuple(entries)))
    wipe = [("object 1", 35.0, 35.0, 19.0), ("object 2", 54.0, 37.0, 15.0), ("object 3", 61.0, 67.0, 15.0)]
    names, note = eb.infer_roles("Wipe the left area.", wipe)
    assert names == ["red sponge", "maroon rectangle area", "lime rectangle area"]
    assert "object 2 the left area" in note and "object 1 is the sponge" in note
    assert "does not hold between the two areas" in eb.infer_roles("Wipe the front area.", wipe)[1]
    assert "this one 2 and 1" in eb.infer_roles("Wipe the left area.", [*wipe[:2], ("object 3", 61.0, 67.0, 19.0)])[1]


def test_ebs_anonymous_sorter_scenes_are_read_by_z_and_planned_over_ebs_sorter(oracle):
    """EB's relative sorter scenes (two objects of one shape and the sorter, anonymous): the sorter is
    the one entry at z 37, the source the one the direction word names by EB's rule, right every
    time; the plan comes back 200 in EB's bins, its steps over the sorter raised to EB's lid (z 37 is
    its top, ours is at bin 27) and its star's release over the sorter's centre; a scene with two
    entries that tall, or with three objects the word cannot tell apart, gets no plan and the reason."""
    server, _ = oracle
    rng = random.Random(3)
    stars = 0
    for _ in range(12):
        scene, task = sample_spatial_episode(rng, "sort", get_profile("default"), eb_wording=True)
        order, entries = _anonymous(scene)
        names, note = eb.infer_roles(task.instruction, entries)
        assert names, note
        observation = eb.observe(eb.EBRequest(task.instruction, tuple(entries)))
        source = order[next(n for n, (key, *_) in enumerate(entries) if f"{key} the " in note)]
        assert source == task.source and "z alone decides it" in note
        assert any("yaw, which EB's text does not give, at 0" in w for w in observation.warnings)
        sorter = next(o for o in observation.scene.objects if o.shape == SORTER)
        objects = ", ".join(f"{key!r}: {list(values)}" for key, *values in entries)
        content = f"Human Instruction: {task.instruction}\nInput: {{{objects}}}"
        status, reply = server.request(
            "POST", "/v1/chat/completions", {"model": "tiny", "messages": [{"role": "user", "content": content}]}
        )
        assert status == 200, reply
        plan = json.loads(reply["choices"][0]["message"]["content"])["executable_plan"]
        assert len(plan) == 7, reply
        release = plan[-1]
        assert release[2] >= 37 + 1  # above EB's lid
        if scene.objects[task.source].shape == "star":
            stars += 1
            assert (release[0], release[1]) == (sorter.x, sorter.y)
    assert stars
    two_tall = [("object 1", 40.0, 20.0, 37.0), ("object 2", 60.0, 50.0, 17.0), ("object 3", 45.0, 70.0, 37.0)]
    assert "this one 2" in eb.infer_roles("Put the left star into the shape sorter.", two_tall)[1]


def test_ebs_demonstrated_grasps_and_releases_come_back_from_our_plan():
    """One EB bin is one grid unit (x, y and Z; an object's z is its centre, a sorter's its lid's
    top): EB's own worked pick, stack and shape-sorter examples, their objects named as each example
    describes them, are planned by the oracle, and the grasp and the release in EB's bins land where
    EB's demonstrations put them: the grasp within 3 bins in x and y and 2 below to 1 above in Z, a
    stack's release within 4 in x and y and 3 in Z, a sorter's within 3.5 in x and y and 0-3 below;
    a pick releases within 5 in x and y, lower than EB's drop from above the container (our plan
    lowers the object inside it)."""
    import math

    from alphaspace import planner
    from alphaspace.tasks import parse_instruction

    demonstrations = json.loads(
        (Path(__file__).parent / "fixtures" / "eb_requests" / "demonstrations.json").read_text()
    )
    families = [shown["family"] for shown in demonstrations]
    assert families == ["pick"] * 2 + ["stack"] * 4 + ["place"] * 4 + ["wipe"] * 8
    for shown in (shown for shown in demonstrations if shown["family"] != "wipe"):
        observation = eb.read_eb_messages([{"role": "user", "content": f"{shown['instruction']}\n{shown['objects']}"}])
        sorter = shown["family"] == "place"
        # every object named, "grey" too; a sorter's colour and yaw, and the objects' yaws, unsaid
        assert len(observation.warnings) == (3 if sorter else 0), observation.warnings
        task = parse_instruction(observation.scene, observation.instruction)
        plan = planner.plan(observation.scene, task)
        ours = [eb.eb_step(observation.scene, observation.raised, action.to_list()) for action in plan.actions]
        theirs = shown["plan"]
        grasp, their_grasp = (next(a for a in plan if a[6] == 0) for plan in (ours, theirs))
        assert math.dist(grasp[:2], their_grasp[:2]) <= 3 and -2 <= grasp[2] - their_grasp[2] <= 1, shown
        release, their_release = ours[-1], theirs[-1]
        if sorter:  # over EB's star hole, the sorter's centre, and above its lid
            assert math.dist(release[:2], their_release[:2]) <= 3.5 and -3 <= release[2] - their_release[2] <= 0, shown
        elif shown["family"] == "stack":
            assert math.dist(release[:2], their_release[:2]) <= 4 and abs(release[2] - their_release[2]) <= 3, shown
        else:
            assert math.dist(release[:2], their_release[:2]) <= 5 and release[2] < their_release[2], shown


def test_ebs_demonstrated_wipes_come_back_from_our_plan():
    """EB's eight worked wipes (its direction variant: "Wipe the horizontal area."), their objects
    named as each example describes them and the area its reasoning names as the target, its axis
    word as the area's yaw: the oracle's grasp of the sponge lands within 6.5 bins of EB's in x and
    y (EB's own grasps lie up to 6.3 bins from the sponge's listed centre) and 1 in Z, its sweep
    runs at EB's height within 2 bins (EB sweeps at 17-18 whatever the sponge's z), and over a
    rectangle its two ends lie within 5.5 bins of the ends of EB's drag (EB drags its triangles off
    their centres: there only the heights are compared). One EB bin is one grid unit here too."""
    import dataclasses
    import math

    from alphaspace import planner
    from alphaspace.tasks import Task
    from alphaspace.world import canonical_yaw

    demonstrations = json.loads(
        (Path(__file__).parent / "fixtures" / "eb_requests" / "demonstrations.json").read_text()
    )
    wipes = [shown for shown in demonstrations if shown["family"] == "wipe"]
    assert len(wipes) == 8
    for shown in wipes:
        entries = [(name, *map(float, xyz)) for name, xyz in shown["objects"].items()]
        scene, _, raised = eb.build_scene(entries)
        target = next(k for k, xyz in enumerate(shown["objects"].values()) if xyz == shown["target"])
        sponge = next(k for k, o in enumerate(scene.objects) if o.shape == "sponge")
        turn = 30 if shown["axis"] == "horizontal" else 0  # along EB's y (90 degrees), or its x
        area = dataclasses.replace(scene.objects[target], yaw=canonical_yaw(scene.objects[target].shape, turn))
        scene = dataclasses.replace(
            scene, objects=tuple(area if k == target else o for k, o in enumerate(scene.objects))
        )
        plan = planner.plan(scene, Task("wipe", sponge, target))
        ours = [eb.eb_step(scene, raised, action.to_list()) for action in plan.actions]
        theirs = shown["plan"]
        grasp, their_grasp = ours[2], theirs[1]
        assert math.dist(grasp[:2], their_grasp[:2]) <= 6.5 and abs(grasp[2] - their_grasp[2]) <= 1, shown
        assert abs(ours[-1][2] - theirs[-1][2]) <= 2 and abs(ours[-2][2] - theirs[-2][2]) <= 2, shown
        if area.shape == "rectangle area":
            (a, b), (c, d) = (o[:2] for o in ours[-2:]), (t[:2] for t in theirs[-2:])
            apart = min(max(math.dist(a, c), math.dist(b, d)), max(math.dist(a, d), math.dist(b, c)))
            assert apart <= 5.5, (ours[-2:], theirs[-2:])
