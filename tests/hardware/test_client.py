"""The bridge client's receiver, history and wait_for (hardware/client.py) over a scripted link.

The link is a stand-in for the websocket: the test puts the bridge's messages in, the
client's receiver thread reads them as it reads a real connection. A bridge that sends what
no bridge should (frames that are not JSON objects) is a raw websockets server. The client
against a real bridge is in test_bridge.py.
"""

import json
import queue
import threading
import time

import pytest
from websockets.exceptions import ConnectionClosed, ConnectionClosedOK
from websockets.sync.server import serve

from gaitdeck.hardware.client import HISTORY, BridgeClient, BridgeError
from tests.support.waiting import wait_until


class ScriptedLink:
    """What the receiver iterates and ``call`` sends to; ``close()`` ends it as a dropped link."""

    def __init__(self):
        self.inbox: queue.Queue = queue.Queue()
        self.sent: list[dict] = []

    def __iter__(self):
        while True:
            item = self.inbox.get()
            if item is None:
                raise ConnectionClosedOK(None, None)
            yield json.dumps(item)

    def send(self, text):
        self.sent.append(json.loads(text))

    def close(self):
        self.inbox.put(None)


@pytest.fixture
def link():
    return ScriptedLink()


@pytest.fixture
def client(link):
    c = BridgeClient("ws://scripted", "token-token-token")
    c._ws, c.connected = link, True  # as connect() leaves it, without hello and auth
    rx = threading.Thread(target=c._receive, daemon=True)
    rx.start()
    yield c
    link.close()
    rx.join(2.0)


def event(name, **fields):
    return {"v": 1, "type": "event", "event": name, **fields}


def feed(client, link, *msgs):
    """Put messages on the link and wait until the receiver has taken them."""
    before = client.mark()
    for m in msgs:
        link.inbox.put(m)
    n = sum(m.get("type") != "telemetry" for m in msgs)
    deadline = time.monotonic() + 2.0
    while client.mark() < before + n:
        assert time.monotonic() < deadline, "the receiver did not take the messages"
        time.sleep(0.001)


def applied(version=None):
    return lambda m: m.get("event") == "applied" and (version is None or m.get("version") == version)


def test_an_event_that_came_before_the_call_is_found_since_the_mark(client, link):
    mark = client.mark()
    feed(client, link, event("applied", version="v1"))  # between the action and wait_for
    t0 = time.monotonic()
    got = client.wait_for(applied("v1"), 2.0, since=mark)
    assert got["version"] == "v1" and time.monotonic() - t0 < 0.1


def test_without_since_only_later_messages_count(client, link):
    feed(client, link, event("applied", version="old"))
    with pytest.raises(BridgeError) as info:
        client.wait_for(applied(), 0.2)
    assert info.value.code == "timeout"
    threading.Timer(0.1, link.inbox.put, [event("applied", version="new")]).start()
    assert client.wait_for(applied(), 2.0)["version"] == "new"


def test_the_first_match_after_the_mark_is_returned(client, link):
    feed(client, link, event("applied", version="before"))
    mark = client.mark()
    feed(client, link, event("staged", version="a"), event("applied", version="a"), event("applied", version="b"))
    assert client.wait_for(applied(), 1.0, since=mark)["version"] == "a"


def test_the_history_is_bounded_and_telemetry_is_not_kept(client, link):
    mark = client.mark()
    feed(client, link, {"v": 1, "type": "telemetry", "samples": []})
    assert client.mark() == mark  # telemetry takes no place in the history
    feed(client, link, *[event("staged", version=f"s{i}") for i in range(HISTORY + 10)])
    assert client.mark() == mark + HISTORY + 10
    assert len(client._history) == HISTORY


def test_a_mark_older_than_the_history_is_an_error_not_a_hang(client, link):
    mark = client.mark()
    feed(client, link, *[event("staged", version=f"s{i}") for i in range(HISTORY + 5)])
    t0 = time.monotonic()
    with pytest.raises(BridgeError) as info:
        client.wait_for(applied(), 5.0, since=mark)
    assert info.value.code == "history" and time.monotonic() - t0 < 0.5
    # what is still kept is still found
    assert client.wait_for(lambda m: m.get("version") == f"s{HISTORY}", 1.0, since=mark)["event"] == "staged"


def test_a_dropped_link_ends_the_wait_at_once(client, link):
    threading.Timer(0.1, link.close).start()
    t0 = time.monotonic()
    with pytest.raises(BridgeError) as info:
        client.wait_for(applied(), 5.0)
    assert info.value.code == "link" and time.monotonic() - t0 < 1.0
    with pytest.raises(BridgeError) as info:
        client.wait_for(applied(), 5.0)  # already down
    assert info.value.code == "link"


def test_a_predicate_that_raises_fails_the_caller(client, link):
    threading.Timer(0.1, link.inbox.put, [event("applied")]).start()
    with pytest.raises(KeyError):
        client.wait_for(lambda m: m["version"] == "v1", 2.0)  # applied without a version


def test_every_message_is_seen_once_and_in_order_while_the_receiver_runs(client, link):
    """wait_for's snapshot of the history and its listener are taken under one lock with the
    receiver's append: the first message after a mark is always the one returned, never lost
    between the two, however the threads interleave."""
    n = 3000

    def feeder():
        for i in range(n):
            link.inbox.put(event("tick", i=i))
            if i % 3 == 0:
                time.sleep(0.0002)

    threading.Thread(target=feeder, daemon=True).start()
    checked = 0
    while (mark := client.mark()) < n:
        got = client.wait_for(lambda m: True, 2.0, since=mark)
        assert got["i"] == mark, (got["i"], mark)  # arrival number k is event k - 1
        checked += 1
    assert checked > 100


def test_a_call_timeout_names_its_own_timeout(client, link):
    with pytest.raises(BridgeError) as info:
        client.call("status", timeout_s=0.2)  # nothing answers
    assert info.value.code == "timeout" and "within 0.2 s" in info.value.message
    assert client._pending == {}


def test_a_call_made_as_the_link_drops_fails_at_once_not_after_its_timeout(client, link):
    """The call checked ``connected`` before it registered its answer slot: when the receiver
    failed the pending calls in between, the new one waited out its whole timeout."""
    real, main, fired = client._lock, threading.current_thread(), []

    class DropFirst:  # the link drops just before the caller takes the lock to register
        def __enter__(self):
            if threading.current_thread() is main and not fired:
                fired.append(1)
                link.close()
                deadline = time.monotonic() + 2.0
                while not any(m.get("type") == "link" for _, m in client._history):
                    assert time.monotonic() < deadline, "the receiver did not end"
                    time.sleep(0.001)
            return real.__enter__()

        def __exit__(self, *exc):
            return real.__exit__(*exc)

    client._lock = DropFirst()
    t0 = time.monotonic()
    with pytest.raises(BridgeError) as info:
        client.call("status", timeout_s=1.0)
    assert fired and info.value.code == "link" and time.monotonic() - t0 < 0.5, info.value


# ---------------------------------------------------------------------------- a bridge that sends garbage

TOKEN = "token-token-token"


@pytest.fixture
def garbage_bridge():
    """A raw websockets server that speaks hello and auth as a bridge does, answers heartbeats,
    and answers a ``status`` with ``server.garbage`` (a frame no bridge sends)."""
    seen = {"closed": threading.Event(), "close": None}

    def handler(ws):
        try:
            for raw in ws:
                m = json.loads(raw)
                if m["type"] == "status":
                    ws.send(server.garbage)
                    continue
                reply = {"v": 1, "type": "ok", "re": m["id"]}
                if m["type"] == "hello":
                    reply.update(type="hello", protocol=1, bridge="fake", profile="fake", rate_hz=100.0)
                elif m["type"] == "auth":
                    reply.update(authenticated=True, status={"state": "standing"})
                ws.send(json.dumps(reply))
        except ConnectionClosed:
            pass
        seen["close"] = ws.close_code
        seen["closed"].set()

    server = serve(handler, "127.0.0.1", 0)
    server.garbage, server.seen = "", seen
    threading.Thread(target=server.serve_forever, daemon=True).start()
    server.url = f"ws://127.0.0.1:{server.socket.getsockname()[1]}"
    yield server
    server.shutdown()


@pytest.mark.parametrize("garbage, why", [("{not json", "not JSON"), ("[1, 2]", "a JSON array"),
                                          ('"standing"', "a JSON string"), (b"\xff\xfe", "not JSON")])
def test_a_frame_that_is_not_a_json_object_closes_the_link_and_fails_what_waits(garbage_bridge, garbage, why,
                                                                                caplog):
    """The receiver thread died on it: the link was marked down with an empty reason while the
    socket stayed open, and nothing said what the bridge had sent."""
    garbage_bridge.garbage = garbage
    c = BridgeClient(garbage_bridge.url, TOKEN, timeout_s=5.0).connect()
    try:
        waited: list[BaseException] = []
        waiter = threading.Thread(target=lambda: waited.append(_raised(c.wait_for, lambda m: False, 5.0)))
        waiter.start()
        time.sleep(0.05)  # the wait is registered
        t0 = time.monotonic()
        with caplog.at_level("ERROR", logger="gaitdeck.bridge.client"):
            with pytest.raises(BridgeError) as info:
                c.call("status")
        assert info.value.code == "link" and time.monotonic() - t0 < 1.0, info.value
        prefix = "the bridge sent a frame that is not a JSON object: "
        assert prefix in info.value.message and why in info.value.message, info.value.message
        assert c.close_reason.startswith(prefix) and why in c.close_reason, c.close_reason
        waiter.join(1.0)
        assert waited and isinstance(waited[0], BridgeError) and waited[0].code == "link", waited
        assert prefix in waited[0].message
        assert not c.connected
        assert any(prefix in r.getMessage() for r in caplog.records)
        assert garbage_bridge.seen["closed"].wait(3.0), "the client left the socket open"
        with pytest.raises(BridgeError) as info:
            c.status()
        assert info.value.code == "link" and prefix in info.value.message
    finally:
        c.close()


def _raised(fn, *args):
    try:
        fn(*args)
    except BaseException as e:  # noqa: BLE001 - returned to the test
        return e
    return None


def test_odd_but_json_object_messages_do_not_end_the_receiver(client, link):
    """A reply id that is a list (unhashable: the receiver died on it) or true (equal to the id 1),
    and a status that is not an object (it became last_status, which the dashboard reads as a
    dict), are off the protocol's replies: counted, never taken for an answer, and the link
    goes on."""
    mid = 1  # the first call's id
    waiter = threading.Thread(target=lambda: client.call("status", timeout_s=2.0))
    waiter.start()
    for m in ({"v": 1, "type": "ok", "re": [1]}, {"v": 1, "type": "ok", "re": True},
              {"v": 1, "type": "status", "status": "walking"}):
        link.inbox.put(m)
    wait_until(lambda: client.bad_messages == 3, 2.0, "the receiver to take the three")
    assert client.connected and waiter.is_alive() and mid in client._pending  # neither was taken for its answer
    assert client.last_status == {}
    link.inbox.put({"v": 1, "type": "status", "re": mid, "status": {"state": "standing"}})
    waiter.join(2.0)
    assert not waiter.is_alive() and client.connected


def test_an_answer_off_the_protocol_fails_its_call_naming_the_field(client, link):
    """A bridge's answer whose known field has the wrong type (``operator`` as a string) is
    not handed to the caller as if it were fine: the call fails with ``bad_reply`` naming it."""
    waiter = {}

    def call():
        try:
            client.call("heartbeat", timeout_s=2.0)
        except BridgeError as e:
            waiter["error"] = e

    t = threading.Thread(target=call)
    t.start()
    wait_until(lambda: 1 in client._pending, 2.0, "the call")
    link.inbox.put({"v": 1, "type": "ok", "re": 1, "operator": "yes"})
    t.join(2.0)
    e = waiter["error"]
    assert e.code == "bad_reply" and e.field == "operator" and "'yes'" in e.message
    assert client.connected and client.bad_messages == 1
