"""Batching per step: a request that arrives while others decode joins them at the next step.

One thread owns the model. With our fast decoder it keeps a ``decoding.RunningBatch``: before each
step it adds the requests that have arrived (at most ``max_batch`` decoding at once), each with its
own grammar, token limit and sampler, and after the step it hands back every answer that ended in
it, so a request neither waits for a batch to finish nor keeps the others waiting once its answer
is done. When nothing is decoding, the first request waits up to ``max_wait_ms`` for the requests on
their way (``announce``: read and being prepared, their grammar built), so that a burst starts
together; a lone request waits for nothing.

Without the fast decoder (``backend: generate``, Hugging Face ``generate``) batches are whole: the
requests gathered as above are decoded together with ``ModelPolicy.generate_ids`` and the next
batch starts when the last of them ends.

``max_queue`` bounds the requests waiting or decoding: one more is refused at once (503) rather than
queued without end.
"""

from __future__ import annotations

import threading
import time
from collections import Counter, deque
from concurrent.futures import CancelledError, Future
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
    abandoned: bool = False  # its client went away: not worth another step

    def abandon(self) -> None:
        """Stop decoding this request (its future, if running, is cancelled at the next step)."""
        self.abandoned = True
        self.future.cancel()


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
        self.sizes: Counter[int] = Counter()  # requests decoding together -> steps (or whole batches) decoded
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

    def _take(self, decoding: int = 0) -> list[Job] | None:
        """The requests to start now, next to ``decoding`` ones: with none decoding, wait for one
        and then for those on their way; else whatever has arrived. None once closed and drained."""
        with self._condition:
            if not decoding:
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
            batch = [self._queue.popleft() for _ in range(min(self.max_batch - decoding, len(self._queue)))]
            self._running += len(batch)
            return batch

    def _done(self, count: int) -> None:
        with self._condition:
            self._running -= count

    def _loop(self) -> None:
        from alphaspace.decoding import Qwen2Decoder

        decoder = getattr(self.policy, "decoder", None)
        if isinstance(decoder, Qwen2Decoder):
            self._loop_steps(decoder)
        else:
            self._loop_batches()

    def _loop_steps(self, decoder: Any) -> None:
        from alphaspace.decoding import RunningBatch

        running = RunningBatch(decoder, self.policy.eos_ids, self.policy.pad_id)
        while (new := self._take(len(running))) is not None:
            live = [job for job in new if job.future.set_running_or_notify_cancel()]  # drop what was cancelled
            self._done(len(new) - len(live))
            if live:
                try:
                    running.add(
                        [job.prompt for job in live],
                        [job.limit for job in live],
                        [job.grammar for job in live],
                        [job.sampler for job in live],
                        live,
                    )
                except Exception as error:  # a prefill that fails fails its requests, not the server
                    self._fail(live, error)
            gone = [job for job in running.requests if job.abandoned]
            if gone:
                running.drop(gone)
                self._fail(gone, CancelledError())
            if not len(running):
                continue
            self.sizes[len(running)] += 1
            try:
                ended = running.step()
            except Exception as error:  # a step that fails fails the requests in it, not the server
                failed = running.requests
                running.clear()
                self._fail(failed, error)
                continue
            for job, ids in ended:
                job.future.set_result(ids)
            self._done(len(ended))

    def _fail(self, jobs: list[Job], error: BaseException) -> None:
        for job in jobs:
            job.future.set_exception(error)
        self._done(len(jobs))

    def _loop_batches(self) -> None:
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
            self._done(len(batch))
