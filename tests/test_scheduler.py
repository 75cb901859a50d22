"""``--scheduler`` does not trust its peer: fake peers (threads with sockets) that never answer,
announce a 2 GiB frame, answer as an HTTP server or echo, and schemes other than tcp:// are each
one line on --scheduler, within a deadline, with no campaign begun."""

from __future__ import annotations

import os
import signal
import socket
import struct
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from synth.campaign import run as campaign_run
from synth.cli import main
from synth.errors import SpecError

pytest.importorskip("dask.distributed")

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
SCRIPT = Path(sys.executable).parent / "synth"
FAST = "samples: 1\nseed: 1\nhorizon: 0.05\n"
DEADLINE = 60.0


def _handshake(info: dict) -> bytes:
    """What a Dask scheduler sends first on every connection: one msgpack frame, length-prefixed."""
    import msgpack
    frame = msgpack.packb(info)
    prelude = struct.pack("<QQ", 1, len(frame))
    return struct.pack("<Q", len(prelude) + len(frame)) + prelude + frame


REAL = _handshake({"compression": None, "python": [3, 11, 7], "pickle-protocol": 5})


def _silent(conn: socket.socket, stop: threading.Event) -> None:
    stop.wait()


def _huge_frame(conn: socket.socket, stop: threading.Event) -> None:
    conn.sendall(struct.pack("<Q", 2 << 30) + b"\0" * 64)
    stop.wait()


def _http(conn: socket.socket, stop: threading.Event) -> None:
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")
    stop.wait()


def _echo(conn: socket.socket, stop: threading.Event) -> None:
    conn.settimeout(0.2)
    while not stop.is_set():
        try:
            data = conn.recv(4096)
        except TimeoutError:
            continue
        except OSError:
            return
        if not data:
            return
        conn.sendall(data)


def _frames_do_not_add_up(conn: socket.socket, stop: threading.Event) -> None:
    conn.sendall(struct.pack("<QQQ", 24, 1, 10 ** 6) + b"\0" * 8)
    stop.wait()


def _handshake_then_silent(conn: socket.socket, stop: threading.Event) -> None:
    """Passes the probe, then never answers Dask's client: its own deadline must end it."""
    conn.sendall(REAL)
    stop.wait()


def _stall_after_the_probe() -> Callable[[socket.socket, threading.Event], None]:
    """A real handshake on the first connection (the probe's); on the next, Dask's client's, the
    announced handshake never arrives: Dask reads it without a deadline of its own."""
    seen = []

    def behave(conn: socket.socket, stop: threading.Event) -> None:
        # Only the first connection is the probe's: Dask's client may connect more than once
        # (a retry under load), and by parity a retry made the next probe's handshake the cut one.
        seen.append(conn)
        conn.sendall(REAL if len(seen) == 1 else REAL[:8])
        stop.wait()
    behave.fresh = _stall_after_the_probe      # type: ignore[attr-defined]  # a new peer per address
    return behave


def _not_a_dask_map(conn: socket.socket, stop: threading.Event) -> None:
    conn.sendall(_handshake({"hello": "world"}))
    stop.wait()


@contextmanager
def fake_peer(behave: Callable[[socket.socket, threading.Event], None]) -> Iterator[str]:
    """A listener on 127.0.0.1 serving every connection with ``behave``; yields its address."""
    srv = socket.create_server(("127.0.0.1", 0))
    srv.settimeout(0.2)
    stop = threading.Event()
    conns: list[socket.socket] = []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            conns.append(conn)
            threading.Thread(target=behave, args=(conn, stop), daemon=True).start()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        yield f"127.0.0.1:{srv.getsockname()[1]}"
    finally:
        stop.set()
        t.join(DEADLINE)
        for c in conns:
            c.close()
        srv.close()


@pytest.fixture
def short_timeouts(monkeypatch):
    """The probe's and the client's deadlines, shortened for the tests."""
    try:
        from synth.campaign import scheduler
    except ImportError:       # before the fix there was no deadline to shorten
        return
    # The fake peers answer from a thread of this process at once: 2 s is generous for what must
    # succeed (the probe's read of a real handshake), and what must fail waits that long.
    monkeypatch.setattr(scheduler, "PROBE_TIMEOUT", 2.0)
    monkeypatch.setattr(scheduler, "CONNECT_TIMEOUT", 2.0)
    monkeypatch.setattr(scheduler, "CLOSE_GRACE", 2.0)


def _within_deadline(fn: Callable[[], object]) -> dict:
    """Run ``fn`` in a thread; fail if it has not returned within DEADLINE (it hung on the peer)."""
    box: dict = {}

    def run() -> None:
        try:
            box["value"] = fn()
        except BaseException as exc:      # noqa: BLE001 - reported below
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(DEADLINE)
    assert not t.is_alive(), f"still waiting on the peer after {DEADLINE:g} s"
    return box


@pytest.mark.parametrize("behave, why", [
    (_silent, "sent no Dask handshake within"),
    (_huge_frame, "announced a first message of 2147483648 bytes"),
    (_http, "announced a first message of"),
    (_echo, "sent no Dask handshake within"),
    (_frames_do_not_add_up, "do not add up"),
    (_not_a_dask_map, "not a Dask handshake"),
    (_handshake_then_silent, "could not connect within"),
    (_stall_after_the_probe(), "could not connect within"),
], ids=["silent", "2GiB-frame", "http", "echo", "bad-frames", "not-dask", "handshake-then-silent",
        "stall-after-probe"])
def test_a_peer_that_is_not_a_dask_scheduler_is_one_line(short_timeouts, behave, why):
    for tcp in (False, True):
        peer = behave.fresh() if hasattr(behave, "fresh") else behave
        with fake_peer(peer) as address:
            addr = "tcp://" + address if tcp else address
            box = _within_deadline(lambda: campaign_run._connect(addr))
            err = box.get("error")
            if "value" in box:
                box["value"].close()
            assert isinstance(err, SpecError), repr(err)
            assert err.field == "--scheduler" and why in str(err) and "\n" not in str(err), str(err)
            assert "tcp://HOST:PORT" in str(err)


def test_a_dask_client_that_never_returns_is_cut_at_the_deadline(short_timeouts, monkeypatch):
    """Dask's own deadline did not hold under load (CI saw its client outlast 60 s after a stalled
    handshake): synth's hard deadline must end the wait however long Dask's client hangs."""
    from distributed import Client

    from synth.campaign import scheduler
    release = threading.Event()
    monkeypatch.setattr(Client, "__init__", lambda self, *a, **k: release.wait(3 * DEADLINE) and None)
    monkeypatch.setattr(Client, "__del__", lambda self: None)
    monkeypatch.setattr(scheduler, "CONNECT_TIMEOUT", 1.0)
    monkeypatch.setattr(scheduler, "CLOSE_GRACE", 1.0)
    try:
        with fake_peer(_handshake_then_silent) as address:
            box = _within_deadline(lambda: campaign_run._connect(address))
    finally:
        release.set()
    err = box.get("error")
    assert isinstance(err, SpecError) and "could not connect within 1 s (no answer)" in str(err), repr(err)


def test_nobody_listening_is_one_line(short_timeouts):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]          # bound, not listening: the connect is refused
        box = _within_deadline(lambda: campaign_run._connect(f"tcp://127.0.0.1:{port}"))
    err = box.get("error")
    assert isinstance(err, SpecError) and "cannot connect" in str(err), repr(err)


@pytest.mark.parametrize("address, why", [
    ("ucx://127.0.0.1:8786", "the scheme 'ucx://' is not supported"),
    ("tls://127.0.0.1:8786", "the scheme 'tls://' is not supported"),
    ("inproc://127.0.0.1/1/1", "the scheme 'inproc://' is not supported"),
    ("ws://host:1", "the scheme 'ws://' is not supported"),
    ("tcp://127.0.0.1", "not a scheduler address"),
    ("127.0.0.1:99999", "not a scheduler address"),
    ("host name:80", "not a scheduler address"),
    ("", "give the scheduler's address"),
])
def test_unknown_schemes_and_malformed_addresses_are_refused_up_front(tmp_path, capsys, monkeypatch, address, why):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(FAST)
    monkeypatch.setattr(campaign_run, "plan", lambda *a, **k: pytest.fail("the designs were derived first"))
    rc = main(["campaign", "--plant", str(PAPER), "--config", str(cfg), "--scheduler", address,
               "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "--scheduler" in err and why in err and err.count("\n") == 1, err
    assert "tcp://HOST:PORT or HOST:PORT" in err
    assert not (tmp_path / "out").exists()


def test_a_silent_listener_ends_the_command_with_exit_2(tmp_path):
    """The whole command, as a user runs it, with the default deadlines: it hung for good."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(FAST)
    with fake_peer(_silent) as address:
        proc = subprocess.Popen([str(SCRIPT), "campaign", "--plant", str(PAPER), "--config", str(cfg),
                                 "--scheduler", "tcp://" + address, "--out", str(tmp_path / "out"), "--quiet"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            _, err = proc.communicate(timeout=DEADLINE)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.communicate()
    assert proc.returncode == 2 and "sent no Dask handshake" in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()
