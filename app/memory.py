"""Keep a long-running server's RSS flat under churning websocket clients (issue 7).

Every websocket client that disconnects leaves its whole connection behind as cyclic
garbage: the CancelledError / ConnectionClosed tracebacks of viser's producer, consumer
and handler tasks point back at their frames, which hold the ServerConnection, its
buffers and two zstd compressor contexts (~0.1 MB of C memory per client, invisible to
the GC's object counts). Only a full (generation 2) collection frees it, and CPython runs
one only when the long-lived object count has grown by 25 %, so hundreds of dead
connections pile up between full collections. glibc then cannot return the freed heap
(live objects sit above it), so RSS ratchets up to each new high-water mark.

A full collection every few seconds frees each dead connection before the next ones
arrive, so the heap never needs to grow; ``malloc_trim(0)`` afterwards hands the freed
pages back to the OS (glibc only; skipped elsewhere).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("visservo.memory")


def _malloc_trim() -> Callable[[], None] | None:
    """glibc's malloc_trim(0), or None where there is no glibc."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int

    def call() -> None:
        trim(0)

    return call


def collect_once(trim: Callable[[], None] | None = None) -> float:
    """One full collection (and trim, if given); returns the time it took in ms."""
    t0 = time.perf_counter()
    gc.collect()
    if trim is not None:
        trim()
    return 1e3 * (time.perf_counter() - t0)


def start_collector(stop_event: threading.Event, period_s: float = 10.0,
                    trim: bool = True, freeze: bool = True) -> threading.Thread:
    """Start a daemon thread running a full ``gc.collect()`` every ``period_s`` seconds
    (then ``malloc_trim(0)`` if ``trim`` and glibc is present) until ``stop_event`` is set.

    With ``freeze`` it first collects and then ``gc.freeze()``s everything alive, so
    call it once the app's long-lived state is built and before clients connect: a full
    collection of the app's ~170k objects holds the GIL ~60 ms (two scene frames), one
    of only the objects made since the freeze well under 5 ms. Frozen objects are never
    collected, so anything built before the call should live for the whole process.
    10 s keeps the garbage of at most ~10 s of client churn alive."""
    if period_s <= 0:
        raise ValueError(f"period_s must be > 0, got {period_s}")
    trimmer = _malloc_trim() if trim else None
    if freeze:
        gc.collect()
        gc.freeze()

    def run() -> None:
        while not stop_event.wait(period_s):
            ms = collect_once(trimmer)
            if ms > 50.0:
                log.debug("full gc took %.0f ms", ms)

    thread = threading.Thread(target=run, name="visservo-gc", daemon=True)
    thread.start()
    return thread
