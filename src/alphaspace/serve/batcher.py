"""Dynamic batching: requests that arrive together are decoded together.

One thread owns the model. It takes the oldest request and, while other requests are on their way
(``announce``: read and being prepared, their grammar built), waits up to ``max_wait_ms`` for them
(at most ``max_batch``); then it decodes the batch with ``ModelPolicy.generate_ids`` (each row keeps
its own grammar, token limit and sampler) and hands each request its ids. A lone request does not
wait at all and decodes at batch 1, where the fast decoder speculates. ``max_queue`` bounds the
requests waiting or decoding: one more is refused at once (503) rather than queued without end.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

from alphaspace.errors import RequestError


@dataclass
class Job:
    prompt: list[int]
    grammar: Any  # the request's answer grammar, or None (unconstrained)
    limit: int  # new tokens at most
    sampler: Any = None  # a decoding.Sampler, or None (greedy)
    future: Future = field(default_factory=Future)


class Batcher:
    def __init__(self, policy: Any, max_batch: int = 32, max_wait_ms: float = 50.0, max_queue: int = 256) -> None:
        if max_batch < 1 or max_queue < 1 or max_wait_ms < 0:
            raise ValueError(
                f"need max_batch >= 1, max_queue >= 1, max_wait_ms >= 0; got {max_batch}, {max_queue}, {max_wait_ms}"
            )
        self.policy = policy
        self.max_batch = max_batch
        self.max_wait = max_wait_ms / 1000
        self.max_queue = max_queue
        self.sizes: Counter[int] = Counter()  # batch size -> batches decoded
        self._queue: deque[Job] = deque()
        self._running = 0
        self._preparing = 0  # announced, not yet submitted
        self._closed = False
        self._condition = threading.Condition()
        self._thread = threading.Thread(target=self._loop, name="alphaspace-batcher", daemon=True)
        self._thread.start()

    @property
    def pending(self) -> int:
        """Requests waiting or being decoded."""
        with self._condition:
            return len(self._queue) + self._running

    def announce(self) -> None:
        """A request is being prepared and will be submitted (or ``withdraw``-n) soon."""
        with self._condition:
            self._preparing += 1

    def withdraw(self) -> None:
        """An announced request that will not be submitted after all."""
        with self._condition:
            self._preparing -= 1
            self._condition.notify()

    def submit(self, job: Job, announced: bool = False) -> Future:
        with self._condition:
            if announced:
                self._preparing -= 1
            if self._closed:
                raise RequestError(503, "the server is shutting down")
            if len(self._queue) + self._running >= self.max_queue:
                busy = f"the server is busy: {self.max_queue} requests are already waiting or decoding"
                raise RequestError(503, busy)
            self._queue.append(job)
            self._condition.notify()
        return job.future

    def close(self) -> None:
        """Decode what is queued, then stop the thread; later submissions are refused."""
        with self._condition:
            self._closed = True
            self._condition.notify()
        self._thread.join()

    def _take(self) -> list[Job] | None:
        with self._condition:
            while not self._queue and not self._closed:
                self._condition.wait()
            if not self._queue:
                return None  # closed and drained
            deadline = time.monotonic() + self.max_wait
            while len(self._queue) < self.max_batch and self._preparing > 0 and not self._closed:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self._condition.wait(remaining)
            batch = [self._queue.popleft() for _ in range(min(self.max_batch, len(self._queue)))]
            self._running = len(batch)
            return batch

    def _loop(self) -> None:
        while (batch := self._take()) is not None:
            live = [job for job in batch if job.future.set_running_or_notify_cancel()]  # drop what was cancelled
            if live:
                self.sizes[len(live)] += 1
                try:
                    results = self.policy.generate_ids(
                        [job.prompt for job in live],
                        [job.grammar for job in live],
                        [job.limit for job in live],
                        [job.sampler for job in live] if any(job.sampler for job in live) else None,
                    )
                except Exception as error:  # one bad batch fails its requests, not the server
                    for job in live:
                        job.future.set_exception(error)
                else:
                    for job, ids in zip(live, results, strict=True):
                        job.future.set_result(ids)
            with self._condition:
                self._running = 0
