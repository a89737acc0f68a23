"""The Zenoh bus: its inbox, and how it reads streams."""

import threading
import time

import pytest

from moomdp.app.launch import free_port
from moomdp.runtime import zenoh_bus
from moomdp.runtime.zenoh_bus import Inbox, ZenohBus, zenoh_config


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


@pytest.mark.parametrize("spin", [0.0, 0.002])
def test_streams_and_other_subscriptions_deliver_every_sample_whether_the_bus_polls_or_not(spin):
    """A polling bus reads a stream's samples from their channel; one that sleeps
    between messages (spin 0) takes them through the callback, which wakes it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    receiver = ZenohBus(zenoh_config("router", listen=[endpoint]), spin)
    sender = ZenohBus(zenoh_config("client", connect=[endpoint]), spin)
    try:
        got = []
        receiver.subscribe("t/stream", lambda key, payload: got.append((key, payload)), stream=True)
        receiver.subscribe("t/plain", lambda key, payload: got.append((key, payload)))
        # a stream in a channel that a sleeping bus would look at only between naps
        assert bool(receiver._streams) == (spin > 0)
        deadline = time.monotonic() + 10
        while {"t/stream", "t/plain"} - {key for key, _ in got}:  # until both reach the sender
            assert time.monotonic() < deadline, f"the probes never arrived: {got}"
            sender.publish("t/stream", b"probe")
            sender.publish("t/plain", b"probe")
            receiver.dispatch(0.1)
        while receiver.dispatch(0.2):  # the probes still on their way
            pass
        got.clear()
        for i in range(50):
            sender.publish("t/stream", b"%d" % i)
            sender.publish("t/plain", b"%d" % i)
        while len(got) < 100 and receiver.dispatch(5.0):
            pass
        assert sorted(got) == sorted((key, b"%d" % i) for key in ("t/stream", "t/plain") for i in range(50))
        assert [p for key, p in got if key == "t/stream"] == [b"%d" % i for i in range(50)]
    finally:
        sender.close()
        receiver.close()


def test_a_quiet_bus_naps_longer_and_sees_the_next_stream_sample_all_the_same():
    """A component waiting for its run looks at its streams every QUIET_NAP once QUIET
    has passed without a delivery, not every NAP (2,000 wake-ups a second, a tenth of a
    core); a delivery makes it look every NAP again."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    receiver = ZenohBus(zenoh_config("router", listen=[endpoint]))
    sender = ZenohBus(zenoh_config("client", connect=[endpoint]))
    try:
        got = []
        receiver.subscribe("t/stream", lambda key, payload: got.append(payload), stream=True)
        deadline = time.monotonic() + 10
        while not got:  # until the subscription reaches the sender
            assert time.monotonic() < deadline, "the probes never arrived"
            sender.publish("t/stream", b"probe")
            receiver.dispatch(0.1)
        while receiver.dispatch(0.2):  # the probes still on their way
            pass
        naps: list[float] = []
        wait = receiver._inbox.wait
        receiver._inbox.wait = lambda timeout: naps.append(timeout) or wait(timeout)
        spell = zenoh_bus.QUIET + 0.3
        assert receiver.dispatch(spell) == 0
        quiet = naps.index(zenoh_bus.QUIET_NAP)  # the first nap once quiet
        assert set(naps[:quiet]) <= {zenoh_bus.NAP} and max(naps[quiet:]) == zenoh_bus.QUIET_NAP
        assert len(naps) - quiet <= 200 * spell  # at most 200 wake-ups a second, not 2,000
        got.clear()
        sender.publish("t/stream", b"after")
        while not got and receiver.dispatch(5.0):
            pass
        assert got == [b"after"]
        naps.clear()
        receiver.dispatch(0.05)
        assert naps and max(naps) == zenoh_bus.NAP  # traffic again: back to short naps
    finally:
        sender.close()
        receiver.close()
