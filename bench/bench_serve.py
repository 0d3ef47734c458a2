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
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from alphaspace import tokens
from alphaspace.evaluation.suites import load_suite


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def start_server(checkpoint: str, port: int, max_batch: int, extra: list[str]) -> subprocess.Popen:
    command = [sys.executable, "-m", "alphaspace.cli", "serve", "--checkpoint", checkpoint, "--port", str(port)]
    server = subprocess.Popen([*command, "--max-batch", str(max_batch), *extra])
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline:
        try:
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
            connection.request("GET", "/health")
            if connection.getresponse().status == 200:
                return server
        except OSError:
            time.sleep(0.5)
    server.kill()
    raise SystemExit("the server did not come up in 180 s")


def bodies(encoding: str, count: int) -> list[bytes]:
    episodes = [e for name in ("standard-900", "spatial-600") for e in load_suite(name).episodes]
    chosen = episodes[:: max(1, len(episodes) // count)][:count]
    return [
        json.dumps(
            {
                "messages": [{"role": "user", "content": tokens.encode_prompt(e.scene, e.task.instruction, encoding)}],
                "temperature": 0,
            }
        ).encode()
        for e in chosen
    ]


def load(port: int, clients: int, duration: float, requests: list[bytes]) -> dict[str, float]:
    """``clients`` threads sending back to back for ``duration`` seconds."""
    latencies: list[float] = []
    errors: list[str] = []
    lock = threading.Lock()
    start = threading.Barrier(clients + 1)
    stop_at = [0.0]

    def client(number: int) -> None:
        connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
        start.wait()
        sent = number
        while time.monotonic() < stop_at[0]:
            body = requests[sent % len(requests)]
            sent += clients
            began = time.monotonic()
            try:
                connection.request("POST", "/v1/chat/completions", body, {"Content-Type": "application/json"})
                response = connection.getresponse()
                reply = response.read()
                ok = response.status == 200
                if ok:
                    tokens.parse_answer(json.loads(reply)["choices"][0]["message"]["content"])
            except Exception as error:  # counted, never retried
                ok, reply = False, str(error).encode()
                connection.close()
                connection = http.client.HTTPConnection("127.0.0.1", port, timeout=120)
            elapsed = time.monotonic() - began
            with lock:
                if ok:
                    latencies.append(elapsed)
                else:
                    errors.append(reply[:200].decode(errors="replace"))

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


def run_levels(args: argparse.Namespace, max_batch: int, levels: list[int], requests: list[bytes]) -> list[dict]:
    port = free_port()
    extra = ["--threads", str(args.threads)] if args.threads else []
    server = start_server(args.checkpoint, port, max_batch, extra)
    try:
        load(port, min(levels), min(5.0, args.duration), requests)  # warm-up: caches, first batches
        results = []
        for clients in levels:
            result = load(port, clients, args.duration, requests) | {"max_batch": max_batch}
            print(json.dumps(result), flush=True)
            results.append(result)
        return results
    finally:
        server.terminate()
        server.wait(timeout=60)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="demo-output/model")
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 8, 32, 64])
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per level")
    parser.add_argument("--baseline-clients", type=int, nargs="*", default=[32], help="levels at --max-batch 1")
    parser.add_argument("--max-batch", type=int, default=32)
    parser.add_argument("--requests", type=int, default=300, help="distinct episodes sent in turn")
    parser.add_argument("--threads", type=int, default=0, help="server's torch threads (0: torch's default)")
    parser.add_argument("--json", type=Path, help="also write the results here")
    args = parser.parse_args()

    encoding = json.loads((Path(args.checkpoint) / "alphaspace.json").read_text()).get("encoding", "compact")
    requests = bodies(encoding, args.requests)
    batched = run_levels(args, args.max_batch, args.clients, requests)
    baseline = run_levels(args, 1, args.baseline_clients, requests) if args.baseline_clients else []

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


if __name__ == "__main__":
    main()
