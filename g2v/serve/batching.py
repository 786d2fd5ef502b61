"""Requests that arrive together share one pass of the translator.

A `Batcher` is one thread that owns the translator. Requests queue up while it decodes; each pass takes every
request waiting (up to `max_batch`), decodes them together (MotionService.tokens) and hands each its tokens.
Nothing is held back to wait for company: a lone request is decoded at once, and under load the batches form by
themselves, from the requests that arrived during the previous pass. `window_s` > 0 makes a pass wait that long
for more requests after the first (a trade of the first one's latency for larger batches; off by default).

If a pass fails, its requests are decoded again one by one, so only a request the models fail on gets the error.
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from collections import Counter
from concurrent.futures import Future
from typing import Callable, Generic, TypeVar

log = logging.getLogger("g2v.serve")

Job = TypeVar("Job")
Result = TypeVar("Result")

_STOP = object()


class Batcher(Generic[Job, Result]):
    def __init__(self, run: Callable[[list[Job]], list[Result]], max_batch: int = 16, window_s: float = 0.0,
                 name: str = "g2v-batch"):
        if max_batch < 1:
            raise ValueError(f"max_batch must be at least 1, got {max_batch}")
        if window_s < 0:
            raise ValueError(f"window_s must be 0 or more, got {window_s}")
        self.run = run
        self.max_batch = max_batch
        self.window_s = window_s
        self.sizes: Counter = Counter()   # batch size -> passes of that size so far (tests, /health)
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Job) -> Future:
        """A future for the job's result (or its exception)."""
        if self._closed:
            raise RuntimeError("the batcher is closed")
        future: Future = Future()
        self._queue.put((job, future))
        return future

    def close(self) -> None:
        """Stop after the requests already queued."""
        if not self._closed:
            self._closed = True
            self._queue.put(_STOP)
            self._thread.join()

    def _loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                return
            batch = [item]
            deadline = time.perf_counter() + self.window_s
            stop = False
            while len(batch) < self.max_batch:
                try:
                    left = deadline - time.perf_counter()
                    item = self._queue.get(timeout=left) if left > 0 else self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is _STOP:
                    stop = True
                    break
                batch.append(item)
            self._pass(batch)
            if stop:
                return

    def _pass(self, batch: list[tuple[Job, Future]]) -> None:
        live = [(job, f) for job, f in batch if f.set_running_or_notify_cancel()]
        if not live:
            return
        self.sizes[len(live)] += 1
        try:
            results = self.run([job for job, _ in live])
        except Exception as e:
            if len(live) == 1:
                live[0][1].set_exception(e)
                return
            log.warning("a batch of %d failed (%s: %s); decoding its requests one by one", len(live),
                        type(e).__name__, e)
            for job, f in live:
                try:
                    f.set_result(self.run([job])[0])
                except Exception as one:
                    f.set_exception(one)
            return
        for (_, f), result in zip(live, results):
            f.set_result(result)
