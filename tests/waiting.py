"""Test helper: wait for something asynchronous, with a generous bound only against hangs."""

from __future__ import annotations

import time

WAIT_S = 15.0


def wait_until(condition, timeout_s: float = WAIT_S) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True
