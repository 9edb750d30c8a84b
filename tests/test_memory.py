"""app.memory: the periodic full collection that frees dead websocket connections."""

from __future__ import annotations

import gc
import threading
import time

import pytest

from app import memory


class _Cycle:
    """Garbage that only a collection frees: it refers to itself."""

    freed = 0

    def __init__(self) -> None:
        self.me = self

    def __del__(self) -> None:
        _Cycle.freed += 1


def test_collector_frees_cyclic_garbage_and_stops_with_its_event():
    stop = threading.Event()
    gc.disable()  # only the collector may collect
    try:
        _Cycle.freed = 0
        for _ in range(100):
            _Cycle()
        assert _Cycle.freed == 0
        thread = memory.start_collector(stop, period_s=0.05, trim=True, freeze=False)
        end = time.perf_counter() + 5.0
        while _Cycle.freed < 100 and time.perf_counter() < end:
            time.sleep(0.01)
        assert _Cycle.freed == 100
    finally:
        gc.enable()
        stop.set()
    thread.join(1.0)
    assert not thread.is_alive()


def test_collector_rejects_a_bad_period():
    with pytest.raises(ValueError, match="period_s"):
        memory.start_collector(threading.Event(), period_s=0.0)
