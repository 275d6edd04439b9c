"""Dynamic batching: concurrent requests share one forward pass, as model servers batch them.

A request's own work (decoding, checks, its object graph) runs per request; what is cheaper in bulk — the
network's forward pass — waits up to ``max_wait`` seconds for other requests, at most ``max_batch`` of
them, then runs once for all in a worker thread, so the event loop keeps reading and checking the next
requests meanwhile. Under light load a request waits at most ``max_wait``; under heavy load batches fill
and the wait is the forward pass of the batch before. One batch runs at a time per server process (the
process has one torch thread: two batches at once would only share it).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from typing import Generic, TypeVar

import anyio.to_thread

__all__ = ["MicroBatcher"]

In = TypeVar("In")
Out = TypeVar("Out")


class MicroBatcher(Generic[In, Out]):
    """Gathers concurrent calls into batches for ``run(items) -> results`` (one result per item, in order).

    Args:
        run: The batched work; runs in a worker thread. An exception fails every call of its batch.
        max_batch: Most items in one call of ``run``.
        max_wait: Seconds the first item of a batch waits for more (0: only those already queued).
    """

    def __init__(self, run: Callable[[list[In]], Sequence[Out]], max_batch: int = 16, max_wait: float = 0.002) -> None:
        if max_batch < 1 or max_wait < 0:
            raise ValueError(f"max_batch {max_batch} (>= 1) and max_wait {max_wait} (>= 0)")
        self.run, self.max_batch, self.max_wait = run, max_batch, max_wait
        self.batches = self.items = self.largest = 0
        """Batches run so far, the items in them, the largest (``GET /v1/version`` reports them)."""
        self._queue: asyncio.Queue[tuple[In, asyncio.Future[Out]]] | None = None
        self._worker: asyncio.Task[None] | None = None

    async def __call__(self, item: In) -> Out:
        """``item``'s result, computed in a batch with the calls that arrive within ``max_wait``."""
        loop = asyncio.get_running_loop()
        if self._queue is None or self._worker is None or self._worker.done():
            self._queue = asyncio.Queue()
            self._worker = loop.create_task(self._serve(self._queue))
        future: asyncio.Future[Out] = loop.create_future()
        await self._queue.put((item, future))
        return await future

    async def _serve(self, queue: asyncio.Queue[tuple[In, asyncio.Future[Out]]]) -> None:
        loop = asyncio.get_running_loop()
        while True:
            batch = [await queue.get()]
            deadline = loop.time() + self.max_wait
            while True:
                while len(batch) < self.max_batch and not queue.empty():
                    batch.append(queue.get_nowait())
                left = deadline - loop.time()
                if len(batch) >= self.max_batch or left <= 0:
                    break
                await asyncio.sleep(min(left, 0.0005))  # polled: no queue.get() cancelled mid-handover
            batch = [(item, future) for item, future in batch if not future.done()]  # a client that left
            if not batch:
                continue
            self.batches, self.items, self.largest = (
                self.batches + 1,
                self.items + len(batch),
                max(self.largest, len(batch)),
            )
            try:
                results = await anyio.to_thread.run_sync(self.run, [item for item, _ in batch])
                if len(results) != len(batch):
                    raise RuntimeError(f"a batch of {len(batch)} gave {len(results)} results")
            except Exception as err:  # every caller of this batch gets it; the worker goes on
                for _, future in batch:
                    if not future.done():
                        future.set_exception(err)
                continue
            for (_, future), result in zip(batch, results, strict=True):
                if not future.done():
                    future.set_result(result)
