"""Helpers for the app tests: a free TCP port, polling, a running Demo."""

from __future__ import annotations

import contextlib
import socket
import time
from collections.abc import Callable, Iterator


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(cond: Callable[[], object], timeout: float = 10.0, every: float = 0.01) -> bool:
    """Poll cond until it is truthy (True) or the timeout passes (False)."""
    end = time.perf_counter() + timeout
    while time.perf_counter() < end:
        if cond():
            return True
        time.sleep(every)
    return bool(cond())


class DownloadClient:
    """Stands in for a viser client: keeps what send_file_download sends, by name."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}

    def send_file_download(self, name: str, content: bytes, **_) -> None:
        self.files[name] = content


@contextlib.contextmanager
def running_demo(freeze_gc: bool = False) -> Iterator:
    """The app (figure8) on a free port without a browser; stopped afterwards."""
    from app.demo import Demo
    from visservo import config

    d = Demo(config.load("figure8"), port=free_port())
    d.start(freeze_gc=freeze_gc)
    try:
        yield d
    finally:
        d.stop()
