"""The receive path (stack.inbox) on a real router: in order, no sample lost, and a wait that ends
when its time is up or a stop asks, although Zenoh's recv has no timeout."""

from __future__ import annotations

import threading
import time

import pytest

from stack.inbox import BATCH, Inbox
from stack.session import open_client, open_router

HANG_S = 30.0  # a wait that has not ended by then never will: the test fails instead of hanging
WAKE = "t/to.x./wake/n"


@pytest.fixture
def sessions():
    router, endpoint = open_router()
    producer, consumer = open_client([endpoint]), open_client([endpoint])
    yield producer, consumer
    for s in (consumer, producer, router):
        s.close()


def returns(fn) -> list:
    """Run `fn` on a thread and give what it returned; fail if it never does."""
    out: list = []
    thread = threading.Thread(target=lambda: out.append(fn()), daemon=True)
    thread.start()
    thread.join(HANG_S)
    assert out, f"still waiting after {HANG_S:g} s"
    return out


def test_take_hands_over_every_queued_sample_in_the_order_put(sessions):
    producer, consumer = sessions
    inbox = Inbox(consumer, "t/to$*.x.$*/**", WAKE)
    got: list[str] = []

    def keep(sample) -> None:
        got.append(sample.payload.to_bytes().decode())

    try:
        pub = producer.declare_publisher("t/to.x./k")
        while not got:  # until the publisher has heard of the subscription
            pub.put(b"probe")
            returns(lambda: inbox.take(keep, time.monotonic() + 0.2))
        for n in range(200):
            pub.put(str(n).encode())
        takes = []
        while len([g for g in got if g != "probe"]) < 200:
            takes += returns(lambda: inbox.take(keep, time.monotonic() + 5))
        assert [g for g in got if g != "probe"] == [str(n) for n in range(200)]
        assert max(takes) <= BATCH  # a flood leaves the loop its turn between batches
    finally:
        inbox.undeclare()


def test_a_wait_ends_when_its_time_is_up_and_when_a_stop_asks(sessions):
    _, consumer = sessions
    inbox = Inbox(consumer, "t/to$*.x.$*/**", WAKE)
    try:
        assert returns(lambda: inbox.take(lambda s: None, time.monotonic() + 0.1)) == [0]  # nothing came
        threading.Timer(0.2, inbox.wake_soon).start()
        assert returns(lambda: inbox.take(lambda s: None, time.monotonic() + 3600)) == [0]
    finally:
        inbox.undeclare()


def test_a_pump_hands_samples_to_its_thread_and_ends_with_the_subscription(sessions):
    producer, consumer = sessions
    inbox = Inbox(consumer, "t/p/*")
    got = threading.Semaphore(0)
    inbox.pump(lambda s: got.release(), "test-pump")
    pub = producer.declare_publisher("t/p/a")
    deadline = time.monotonic() + HANG_S
    while not got.acquire(timeout=0.1):
        assert time.monotonic() < deadline, "the pump handed nothing"
        pub.put(b"x")
    inbox.undeclare()
    assert not any(t.name == "test-pump" and t.is_alive() for t in threading.enumerate())
