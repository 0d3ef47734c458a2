"""Load on ``alphaspace serve`` over loopback: throughput, p50 / p99 latency and errors for several
numbers of concurrent clients, and the same server decoding one request at a time as the baseline.

    .venv/bin/python bench/bench_serve.py --checkpoint demo-output/model \
        [--clients 1 8 32 64] [--duration 60] [--baseline-clients 32] [--json runs/bench_serve.json]

The server runs as its own process (``alphaspace serve``, loopback only), started once with dynamic
batching and once with ``--max-batch 1``. Each client is a thread with one persistent connection that
sends ``POST /v1/chat/completions`` with our prompt (``tokens.encode_prompt``, as ``--policy api
--prompt-style model`` sends it) for episodes of ``standard-900`` and ``spatial-600`` in turn, and
waits for the answer before sending the next. A request counts as an error unless it gets a 200
whose answer parses. Bounded: ``--duration`` seconds per level, no retries. Prints Markdown.

``--compare`` puts three setups side by side on the same checkpoint and the same prompts:

* ``ours``: ``alphaspace serve --checkpoint CKPT`` (our decoder, the grounded grammar);
* ``proxy``: ``alphaspace serve --checkpoint CKPT --vllm-base ...`` in front of vLLM;
* ``vllm``: vLLM alone, its client in this process doing what ``serve.engines.VLLMEngine`` does
  (the checkpoint's chat template, the request's Lark grammar, ``/v1/completions``), that work
  timed as the client's.

For each, success on ``--success`` suites (``alphaspace eval --policy api --prompt-style model``'s
path for the two servers; for vLLM alone a policy around the same client, judged by the same runner)
and the load levels; then one Markdown table with the ratio of plans/s, ours / vLLM alone. vLLM is
started from ``--vllm-venv`` with ``scripts/vllm_serve.sh`` after ``ours`` has run (so it does not
share the cores with it), unless ``--vllm-base`` names one already running:

    .venv/bin/python bench/bench_serve.py --checkpoint demo-output/model --compare \
        [--setups ours proxy vllm] [--duration 20] [--success eb-spatial-24:physics standard-900:kinematic]
"""

from __future__ import annotations

import argparse
import asyncio
import http.client
import json
import os
import platform
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from alphaspace import tokens
from alphaspace.evaluation.suites import load_suite

REPO = Path(__file__).resolve().parents[1]
SETUPS = {"ours": "ours", "proxy": "ours → vLLM", "vllm": "vLLM alone"}
Ask = Callable[[Any, str], str]  # (scene, instruction) -> the answer's text; raises on any failure


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def start_server(checkpoint: str, port: int, max_batch: int, extra: list[str]) -> subprocess.Popen:
    command = [sys.executable, "-m", "alphaspace.cli", "serve", "--checkpoint", checkpoint, "--port", str(port)]
    server = subprocess.Popen([*command, "--max-batch", str(max_batch), *extra])
    if healthy(port, server, 180, 0.5):
        return server
    server.kill()
    raise SystemExit("the server exited or did not come up in 180 s")


def healthy(port: int, server: subprocess.Popen, seconds: float, pause: float) -> bool:
    """Whether ``GET /health`` on ``port`` answers 200 within ``seconds``; False at once if ``server``
    exits first."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and server.poll() is None:
        try:
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
            connection.request("GET", "/health")
            if connection.getresponse().status == 200:
                return True
        except OSError:
            time.sleep(pause)
    return False


def start_vllm(checkpoint: str, port: int, venv: Path, log: Path, seconds: float = 600) -> subprocess.Popen:
    """vLLM as ``make vllm`` starts it (``scripts/vllm_serve.sh``), in a session of its own so its
    engine's processes stop with it (``stop_vllm``); its output goes to ``log``."""
    with log.open("w") as out:
        server = subprocess.Popen(
            [str(REPO / "scripts" / "vllm_serve.sh"), checkpoint, str(port)],
            env=os.environ | {"VLLM_VENV": str(venv)},
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    if healthy(port, server, seconds, 2):
        return server
    if server.poll() is not None:
        raise SystemExit(f"vLLM exited with {server.returncode} while starting; its log: {log}")
    stop_vllm(server)
    raise SystemExit(f"vLLM did not come up in {seconds:.0f} s; its log: {log}")


def stop_vllm(server: subprocess.Popen) -> None:
    os.killpg(server.pid, signal.SIGTERM)
    try:
        server.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(server.pid, signal.SIGKILL)
        server.wait()


def load_episodes(count: int) -> list[Any]:
    episodes = [e for name in ("standard-900", "spatial-600") for e in load_suite(name).episodes]
    return episodes[:: max(1, len(episodes) // count)][:count]


def chat_client(port: int, encoding: str) -> Ask:
    """One client of ``alphaspace serve``: a persistent connection, our prompt as a chat message."""
    state = {"connection": http.client.HTTPConnection("127.0.0.1", port, timeout=120)}

    def ask(scene: Any, instruction: str) -> str:
        prompt = tokens.encode_prompt(scene, instruction, encoding)
        body = json.dumps({"messages": [{"role": "user", "content": prompt}], "temperature": 0})
        try:
            state["connection"].request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
            response = state["connection"].getresponse()
            reply = response.read()
        except Exception:
            state["connection"].close()
            state["connection"] = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            raise
        if response.status != 200:
            raise RuntimeError(reply[:200].decode(errors="replace"))
        return json.loads(reply)["choices"][0]["message"]["content"]

    return ask


class LarkClient:
    """vLLM alone, asked as ``alphaspace serve --vllm-base`` asks it: ``VLLMEngine`` here, in the
    client (its start-up check, the chat template's prompt, the request's grounded Lark grammar and
    token limit, its ``/v1/completions`` call), on one event loop in a thread of its own. Any number
    of threads may ``ask``; the request's building runs in the loop's worker threads, as in the
    server, and counts in its latency."""

    def __init__(self, checkpoint: str, base_url: str, timeout: float = 600.0) -> None:
        from alphaspace.serve.engines import VLLMEngine

        self.engine = VLLMEngine(checkpoint, base_url, timeout=timeout)
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

    def ask(self, scene: Any, instruction: str) -> str:
        prompt = tokens.encode_prompt(scene, instruction, self.engine.encoding)
        running = asyncio.run_coroutine_threadsafe(self.engine.complete(prompt, scene, instruction), self.loop)
        return running.result().text

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(timeout=10)


class AskPolicy:
    """Any ``ask`` as a policy the evaluation runner takes: ``answer_batch`` gives each episode's
    text (or the ``PolicyError`` it failed with), ``concurrency`` at a time, in the episodes' order;
    the runner parses them (``tokens.parse_reply``) and judges them."""

    def __init__(self, name: str, ask: Ask, concurrency: int) -> None:
        self.name = name
        self.ask = ask
        self.concurrency = concurrency

    def answer_batch(self, episodes: Sequence[Any]) -> list[Any]:
        from alphaspace.errors import PolicyError

        def one(episode: Any) -> Any:
            scene, task = episode
            try:
                return self.ask(scene, task.instruction)
            except Exception as error:
                return PolicyError("api-error", f"{type(error).__name__}: {error}")

        with ThreadPoolExecutor(self.concurrency) as pool:
            return list(pool.map(one, episodes))


def load(make_client: Callable[[], Ask], clients: int, duration: float, episodes: list[Any]) -> dict[str, Any]:
    """``clients`` threads asking back to back for ``duration`` seconds; an answer counts when it
    parses, anything else is an error (never retried). The time is the client's: building the
    request, the round trip, reading the answer."""
    latencies: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    start = threading.Barrier(clients + 1)
    stop_at = [0.0]

    def client(number: int) -> None:
        ask = make_client()
        start.wait()
        sent = number
        while time.monotonic() < stop_at[0]:
            episode = episodes[sent % len(episodes)]
            sent += clients
            began = time.monotonic()
            try:
                tokens.parse_answer(ask(episode.scene, episode.task.instruction))
                ok, why = True, ""
            except Exception as error:  # counted, never retried
                ok, why = False, f"{type(error).__name__}: {error}"
            elapsed = time.monotonic() - began
            with lock:
                if ok:
                    latencies.append(elapsed)
                else:
                    errors.append(why[:200])

    threads = [threading.Thread(target=client, args=(n,)) for n in range(clients)]
    for thread in threads:
        thread.start()
    began = time.monotonic()
    stop_at[0] = began + duration
    start.wait()
    for thread in threads:
        thread.join()
    wall = time.monotonic() - began
    ordered = sorted(latencies) or [float("nan")]
    return {
        "clients": clients,
        "answers": len(latencies),
        "errors": len(errors),
        "plans_per_s": len(latencies) / wall,
        "p50_ms": 1000 * statistics.median(ordered),
        "p99_ms": 1000 * ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))],
        "wall_s": wall,
        "first_error": errors[0] if errors else "",
    }


def run_levels(make_client: Callable[[], Ask], levels: list[int], duration: float, episodes: list[Any]) -> list[dict]:
    load(make_client, min(levels), min(5.0, duration), episodes)  # warm-up: caches, first batches
    results = []
    for clients in levels:
        result = load(make_client, clients, duration, episodes)
        print(json.dumps(result), flush=True)
        results.append(result)
    return results


def classic(args: argparse.Namespace, encoding: str, episodes: list[Any]) -> None:
    """Batched serving against ``--max-batch 1`` serving, both ours."""

    def levels(max_batch: int, clients: list[int]) -> list[dict]:
        port = free_port()
        server = start_server(args.checkpoint, port, max_batch, threads(args))
        try:
            results = run_levels(lambda: chat_client(port, encoding), clients, args.duration, episodes)
            return [r | {"max_batch": max_batch} for r in results]
        finally:
            server.terminate()
            server.wait(timeout=60)

    batched = levels(args.max_batch, args.clients)
    baseline = levels(1, args.baseline_clients) if args.baseline_clients else []
    print(f"\nMachine: {platform.machine()}, {os.cpu_count()} cores; checkpoint {args.checkpoint}; {args.duration:g} s")
    print("\n| server | clients | plans/s | p50 | p99 | errors | answers |\n|---|---|---|---|---|---|---|")
    for row in batched + baseline:
        name = f"batched (max {row['max_batch']})" if row["max_batch"] > 1 else "batch 1"
        print(
            f"| {name} | {row['clients']} | {row['plans_per_s']:.1f} | {row['p50_ms']:.0f} ms | {row['p99_ms']:.0f} ms"
            f" | {row['errors']} | {row['answers']} |"
        )
    for row in baseline:
        same = next((b for b in batched if b["clients"] == row["clients"]), None)
        if same and row["plans_per_s"]:
            ratio = same["plans_per_s"] / row["plans_per_s"]
            print(f"\nAt {row['clients']} clients, batched / batch 1: {ratio:.2f}x")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"batched": batched, "baseline": baseline}, indent=1))


def threads(args: argparse.Namespace) -> list[str]:
    return ["--threads", str(args.threads)] if args.threads else []


def success(policy: Any, suites: list[tuple[str, str]], episodes: int, workers: int | None) -> list[dict]:
    """Each (suite, judge) through ``policy``, judged by the evaluation runner."""
    from alphaspace.evaluation.runner import evaluate

    results = []
    for name, judge in suites:
        result = evaluate(load_suite(name, episodes), policy, judge, workers=workers)
        summary = result.summary()
        row = {key: summary[key] for key in ("suite", "judge", "episodes", "successes", "success_rate", "refused")}
        row |= {"lost": summary["lost_episodes"], "plans_per_s": summary["plans_per_second"]}
        print(json.dumps(row), flush=True)
        results.append(row)
    return results


def compare(args: argparse.Namespace, encoding: str, episodes: list[Any]) -> dict[str, Any]:
    """The three setups, each its success and its load levels, one after another: only the setup
    measured (and vLLM behind the proxy) runs at a time, but for ``--vllm-base``'s own server."""
    suites = [(s.split(":")[0], s.split(":")[1] if ":" in s else "physics") for s in args.success]
    found: dict[str, Any] = {}
    vllm, vllm_base, log = None, args.vllm_base, None
    timings: dict[str, float] = {}
    try:
        for setup in args.setups:
            began = time.monotonic()
            print(f"\n== {SETUPS[setup]} ==", flush=True)
            if setup in ("proxy", "vllm") and vllm_base is None:
                port = free_port()
                log = Path(tempfile.mkdtemp(prefix="bench-serve-")) / "vllm.log"
                print(f"starting vLLM on port {port} from {args.vllm_venv} (log: {log})", flush=True)
                vllm = start_vllm(args.checkpoint, port, args.vllm_venv, log)
                vllm_base = f"http://127.0.0.1:{port}/v1"
                timings["vllm_start_s"] = time.monotonic() - began
            found[setup] = measure(setup, args, encoding, vllm_base, suites, episodes)
            timings[f"{setup}_s"] = time.monotonic() - began
    finally:
        if vllm is not None:
            stop_vllm(vllm)
    return {"setups": found, "timings": timings, "vllm_log": str(log) if log else None}


def measure(
    setup: str, args: argparse.Namespace, encoding: str, vllm_base: str | None, suites: list, episodes: list
) -> dict[str, Any]:
    """One setup: its success on ``suites``, then its load levels."""
    from alphaspace.evaluation.runner import make_policy

    name = Path(args.checkpoint).resolve().name
    workers = args.workers or None
    if setup == "vllm":
        lark = LarkClient(args.checkpoint, vllm_base or "")
        try:
            policy = AskPolicy(f"vllm+lark:{name}", lark.ask, args.eval_concurrency)
            found = {"success": success(policy, suites, args.success_episodes, workers)}
            return found | {"levels": run_levels(lambda: lark.ask, args.clients, args.duration, episodes)}
        finally:
            lark.close()
    port = free_port()
    extra = threads(args) if setup == "ours" else ["--vllm-base", vllm_base or ""]
    server = start_server(args.checkpoint, port, args.max_batch, extra)
    try:
        api = f"http://127.0.0.1:{port}/v1"
        policy = make_policy(
            "api", model=name, api_base=api, encoding=encoding, timeout=args.timeout, prompt_style="model",
            concurrency=args.eval_concurrency,
        )  # fmt: skip
        found = {"success": success(policy, suites, args.success_episodes, workers)}
        return found | {
            "levels": run_levels(lambda: chat_client(port, encoding), args.clients, args.duration, episodes)
        }
    finally:
        server.terminate()
        server.wait(timeout=60)


def cell(row: dict[str, Any] | None) -> list[str]:
    if row is None:
        return ["–", "–", "–"]
    return [f"{row['plans_per_s']:.1f}", f"{row['p50_ms']:,.0f} / {row['p99_ms']:,.0f}", str(row["errors"])]


def compare_tables(found: dict[str, Any], clients: list[int]) -> str:
    """Success per setup and suite, then one row per load level: each setup's plans/s, p50 / p99 and
    errors, and plans/s ours / vLLM alone."""
    setups = [s for s in SETUPS if s in found]
    lines = ["| setup | " + " | ".join(f"{r['suite']} ({r['judge']})" for r in found[setups[0]]["success"]) + " |"]
    lines.append("|---" * (1 + len(found[setups[0]]["success"])) + "|")
    for setup in setups:
        cells = []
        for row in found[setup]["success"]:
            lost = sum(row["lost"].values())
            extra = f", {lost} lost ({', '.join(f'{k} {v}' for k, v in sorted(row['lost'].items()))})" if lost else ""
            cells.append(f"{row['successes']}/{row['episodes']} ({100 * row['success_rate']:.1f}%){extra}")
        lines.append(f"| {SETUPS[setup]} | " + " | ".join(cells) + " |")
    header = "| clients | " + " | ".join(f"{SETUPS[s]}: plans/s | p50 / p99 ms | errors" for s in setups)
    ratio = "ours" in found and "vllm" in found
    lines += ["", header + (" | plans/s ours / vLLM alone |" if ratio else " |")]
    lines.append("|---" * (1 + 3 * len(setups) + ratio) + "|")
    for level in clients:
        rows = {s: next((r for r in found[s]["levels"] if r["clients"] == level), None) for s in setups}
        cells = [c for s in setups for c in cell(rows[s])]
        if ratio:
            ours, theirs = rows["ours"], rows["vllm"]
            good = ours and theirs and theirs["plans_per_s"]
            cells.append(f"{ours['plans_per_s'] / theirs['plans_per_s']:.2f}×" if good else "–")
        lines.append(f"| {level} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="demo-output/model")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 8, 32, 64])
    parser.add_argument("--duration", type=float, help="seconds per level (default 60, with --compare 20)")
    parser.add_argument("--baseline-clients", type=int, nargs="*", default=[32], help="levels at --max-batch 1")
    parser.add_argument("--max-batch", type=int, default=32)
    parser.add_argument("--requests", type=int, default=300, help="distinct episodes sent in turn")
    parser.add_argument("--threads", type=int, default=0, help="server's torch threads (0: torch's default)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    group = parser.add_argument_group("--compare: our server, our server in front of vLLM, vLLM alone")
    group.add_argument("--compare", action="store_true", help="the three setups side by side (no batch-1 baseline)")
    group.add_argument("--setups", nargs="+", choices=list(SETUPS), default=list(SETUPS), help="in this order")
    group.add_argument(
        "--success",
        nargs="*",
        default=["eb-spatial-24:physics", "standard-900:kinematic"],
        help="SUITE:JUDGE pairs each setup is evaluated on (none: load only)",
    )
    group.add_argument("--success-episodes", type=int, default=0, help="episodes of each suite (0: all)")
    group.add_argument("--eval-concurrency", type=int, default=32, help="requests in flight while evaluating")
    group.add_argument("--timeout", type=float, default=120.0, help="seconds per request while evaluating")
    group.add_argument("--workers", type=int, default=0, help="judging processes (0: every core)")
    group.add_argument("--vllm-base", help="a vLLM server already serving the checkpoint (default: start one)")
    group.add_argument(
        "--vllm-venv",
        type=Path,
        default=Path(os.environ.get("VLLM_VENV", REPO / ".venv-vllm")),
        help="the vLLM environment to start it from (default $VLLM_VENV, else .venv-vllm)",
    )
    args = parser.parse_args()

    encoding = json.loads((Path(args.checkpoint) / "alphaspace.json").read_text()).get("encoding", "compact")
    episodes = load_episodes(args.requests)
    args.duration = args.duration or (20.0 if args.compare else 60.0)
    if not args.compare:
        classic(args, encoding, episodes)
        return
    began = time.monotonic()
    result = compare(args, encoding, episodes)
    result["wall_s"] = time.monotonic() - began
    print(
        f"\nMachine: {platform.machine()}, {os.cpu_count()} cores; checkpoint {args.checkpoint}; "
        f"{args.duration:g} s per level; {result['wall_s'] / 60:.1f} min in all\n"
    )
    print(compare_tables(result["setups"], args.clients))
    for setup, found in result["setups"].items():
        for row in found["levels"]:
            if row["first_error"]:
                print(f"{SETUPS[setup]}, {row['clients']} clients, first error: {row['first_error']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result | {"args": vars(args)}, indent=1, default=str))


if __name__ == "__main__":
    main()
