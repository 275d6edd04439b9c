"""MicroBatcher: concurrent calls gathered into batches, in order, and a failing batch fails only its calls."""

from __future__ import annotations

import asyncio

import pytest

pytest.importorskip("anyio", reason="dynamic batching needs anyio: pip install 'kgnav[serve]'")

from kgnav.serve.batching import MicroBatcher


def test_concurrent_calls_are_batched_and_answered_in_order() -> None:
    seen: list[list[int]] = []

    def double(items: list[int]) -> list[int]:
        seen.append(items)
        return [2 * i for i in items]

    batcher = MicroBatcher(double, max_batch=4, max_wait=0.05)

    async def main() -> list[int]:
        return list(await asyncio.gather(*(batcher(i) for i in range(10))))

    assert asyncio.run(main()) == [2 * i for i in range(10)]
    assert [len(b) for b in seen] == [4, 4, 2] and [i for b in seen for i in b] == list(range(10))
    assert (batcher.batches, batcher.items, batcher.largest) == (3, 10, 4)


def test_a_failing_batch_fails_its_calls_and_the_next_batch_runs() -> None:
    def picky(items: list[int]) -> list[int]:
        if 3 in items:
            raise ValueError("three")
        return items

    batcher = MicroBatcher(picky, max_batch=2, max_wait=0.0)

    async def main() -> list[object]:
        first = await asyncio.gather(batcher(3), return_exceptions=True)
        return [*first, await batcher(5)]

    out = asyncio.run(main())
    assert isinstance(out[0], ValueError) and out[1] == 5


def test_a_lone_call_waits_at_most_max_wait() -> None:
    batcher = MicroBatcher(lambda items: items, max_batch=16, max_wait=0.01)

    async def main() -> float:
        loop = asyncio.get_running_loop()
        start = loop.time()
        assert await batcher(7) == 7
        return loop.time() - start

    assert asyncio.run(main()) < 0.5


@pytest.mark.parametrize(("max_batch", "max_wait"), [(0, 0.0), (4, -1.0)])
def test_bad_settings_are_refused(max_batch: int, max_wait: float) -> None:
    with pytest.raises(ValueError, match="max_batch"):
        MicroBatcher(lambda items: items, max_batch, max_wait)
