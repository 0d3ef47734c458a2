import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import ClassVar

import pytest

from alphaspace import planner, tokens
from alphaspace.evaluation.suites import load_suite
from alphaspace.policies import ChatAPIPolicy, RandomPolicy, respond
from alphaspace.tasks import parse_instruction


class FakeChatServer(BaseHTTPRequestHandler):
    """An OpenAI-compatible endpoint that answers with the oracle's plan, nonsense, or too slowly."""

    mode = "oracle"
    requests: ClassVar[list[dict]] = []

    def do_POST(self):
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        FakeChatServer.requests.append(body)
        prompt = body["messages"][-1]["content"]
        mode = self.mode
        if mode == "slow":
            time.sleep(1.5)
            return  # the client has given up by now
        if mode == "broken":
            data = b'{"error": {"message": "boom"}}'
            self.send_response(500)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)
            return
        if mode == "oracle":
            scene, instruction = tokens.decode_desk(prompt, "default")
            content = (
                "```\n" + tokens.encode_answer(planner.plan(scene, parse_instruction(scene, instruction))) + "\n```"
            )
        else:
            content = "I would pick it up carefully."
        reply = {
            "id": "x",
            "object": "chat.completion",
            "created": 0,
            "model": body["model"],
            "choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": content}}],
        }
        data = json.dumps(reply).encode()
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args):
        pass


@pytest.fixture
def server():
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), FakeChatServer)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}/v1"
    httpd.shutdown()


def _episodes(count=3):
    return [(e.scene, e.task) for e in load_suite("eb-subset-24").episodes[:count]]


def test_chat_policy_sends_the_prompt_and_parses_the_answer(server, monkeypatch):
    monkeypatch.setenv("TEST_KEY", "secret")
    FakeChatServer.mode, FakeChatServer.requests = "oracle", []
    policy = ChatAPIPolicy("gpt-fake", api_base=server, api_key_env="TEST_KEY", timeout=5, max_retries=0)
    episodes = _episodes()
    responses = respond(policy, episodes)
    assert [r.plan.actions for r in responses] == [planner.plan(s, t).actions for s, t in episodes]
    sent = FakeChatServer.requests[0]
    assert sent["model"] == "gpt-fake" and sent["temperature"] == 0
    assert "Step k:" in sent["messages"][0]["content"] and "<desk>" in sent["messages"][1]["content"]


def test_chat_policy_reports_nonsense_errors_and_timeouts(server):
    policy = ChatAPIPolicy("m", api_base=server, timeout=0.5, max_retries=0)
    FakeChatServer.mode = "nonsense"
    (response,) = respond(policy, _episodes(1))
    assert response.plan is None and response.error_kind == "format" and "expected a line" in response.error
    FakeChatServer.mode = "slow"
    (response,) = respond(policy, _episodes(1))
    assert response.error_kind == "timeout"
    FakeChatServer.mode = "broken"
    (response,) = respond(policy, _episodes(1))
    assert response.error_kind == "api-error"


def test_random_policy_is_valid_and_repeatable():
    episodes = _episodes(5)
    first = respond(RandomPolicy(), episodes)
    assert all(r.plan is not None and len(r.plan.actions) == 7 for r in first)
    assert [r.answer for r in first] == [r.answer for r in respond(RandomPolicy(), list(episodes))]
    assert first[0].answer != first[1].answer
    assert [r.answer for r in respond(RandomPolicy(seed=1), episodes)] != [r.answer for r in first]


class PlansOnly:
    """A policy that gives plans, not text (like the oracle)."""

    def plan_batch(self, episodes):
        return [planner.plan(scene, task) for scene, task in episodes]


def test_plan_only_policy_through_respond():
    episodes = _episodes(2)
    responses = respond(PlansOnly(), episodes)
    assert all(tokens.parse_answer(r.answer) == r.plan for r in responses)
