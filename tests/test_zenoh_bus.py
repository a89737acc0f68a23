"""The parts of the Zenoh bus that need no Zenoh session."""

import threading

from moomdp.zenoh_bus import Inbox


def test_a_wait_with_a_timeout_returns_without_a_delivery():
    """CPython 3.11's ``SimpleQueue.get(timeout)`` sleeps until the next put when its
    deadline passes early in the call, which a nanosecond timeout makes frequent (about
    one call in 400 here); the inbox's wait must return. A watchdog delivers after 10 s,
    so a wait that would have slept through shows as rescued."""
    inbox = Inbox()
    done, rescued = threading.Event(), []

    def watchdog() -> None:
        if not done.wait(10.0):
            rescued.append(True)
            inbox.put(("rescue",))

    threading.Thread(target=watchdog, daemon=True).start()
    for _ in range(20_000):
        inbox.put(("sample",))
        assert inbox.take() == ("sample",)  # taken without waiting, as dispatch does
        inbox.wait(1e-9)
        if rescued:
            break
    done.set()
    assert not rescued and inbox.take() is None
