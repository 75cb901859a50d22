"""Connecting to a Dask scheduler named by ``--scheduler``, without trusting what answers there.

Dask's client trusts its peer: it waits for the peer's handshake without a deadline (a listener
that never answers hangs synth for good), allocates whatever length the peer's first 8 bytes
announce (2 GiB from a hostile peer, 3 EiB from an HTTP server's "HTTP/1.1"), and fails with
AssertionError against an echo server or TypeError on ``ucx://`` and ``tls://``. So, before
Dask sees the address:

1. the address must be ``tcp://HOST:PORT`` or ``HOST:PORT`` (any other scheme is refused up
   front, saying what is accepted);
2. a raw socket probe, bounded by :data:`PROBE_TIMEOUT`, connects and reads the first message a
   Dask scheduler sends unasked on every connection (its handshake, about 60 bytes: one frame
   holding a msgpack map of ``compression``, ``python`` and ``pickle-protocol``). A length
   above :data:`MAX_HANDSHAKE`, frames that do not add up, or a payload that is not that map
   mean the peer is not a Dask scheduler;
3. then Dask's own client connects, under an overall deadline of :data:`CONNECT_TIMEOUT`,
   and any failure of its own is one line too.

Every refusal is a :class:`SpecError` on ``--scheduler``: one line, exit 2.
"""

from __future__ import annotations

import re
import socket
import struct
import threading
import time
from typing import Any

from synth.errors import SpecError

FIELD = "--scheduler"
ACCEPTED = "tcp://HOST:PORT or HOST:PORT"
PROBE_TIMEOUT = 10.0          # s, for the TCP connect and for the scheduler's handshake
CONNECT_TIMEOUT = 30.0        # s, for Dask's client to connect and register
CLOSE_GRACE = 5.0             # s past CONNECT_TIMEOUT before synth stops waiting on Dask
MAX_HANDSHAKE = 1 << 16       # bytes; a scheduler's handshake is about 60
MAX_FRAMES = 16

_HOST = re.compile(r"^(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+)$")


def _refuse(address: str, why: str) -> SpecError:
    return SpecError(f"{address!r}: {why}", field=FIELD)


def parse_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of a ``tcp://HOST:PORT`` or ``HOST:PORT`` address; anything else is refused."""
    if not isinstance(address, str) or not address.strip():
        raise SpecError(f"give the scheduler's address as {ACCEPTED}", field=FIELD)
    text = address.strip()
    if "://" in text:
        scheme, text = text.split("://", 1)
        if scheme.lower() != "tcp":
            raise _refuse(address, f"the scheme {scheme + '://'!r} is not supported; synth connects to a Dask "
                          f"scheduler over plain TCP only: give {ACCEPTED}")
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or not 1 <= int(port) <= 65535 or not _HOST.match(host):
        raise _refuse(address, f"not a scheduler address; give {ACCEPTED} with a port in 1..65535, "
                      "e.g. tcp://127.0.0.1:8786")
    return host.strip("[]"), int(port)


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < n:
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        block = sock.recv(min(n - len(data), 1 << 16))
        if not block:
            raise ConnectionError("the peer closed the connection")
        data += block
    return bytes(data)


def _handshake_problem(body: bytes) -> str | None:
    """None when ``body`` (after the 8-byte length) is a Dask handshake, else what it is not."""
    if len(body) < 16:
        return "its first message is too short for a Dask handshake"
    (n,) = struct.unpack_from("<Q", body)
    if not 1 <= n <= MAX_FRAMES or len(body) < 8 * (1 + n):
        return f"its first message announces {n} frames"
    lengths = struct.unpack_from(f"<{n}Q", body, 8)
    if 8 * (1 + n) + sum(lengths) != len(body):
        return "the frames of its first message do not add up to its length"
    try:
        import msgpack
    except ImportError:      # pragma: no cover - a dependency of distributed
        return None
    try:
        info = msgpack.unpackb(body[8 * (1 + n):8 * (1 + n) + lengths[0]], raw=False, strict_map_key=False)
    except Exception:        # noqa: BLE001 - msgpack raises several kinds on garbage
        return "its first message is not msgpack"
    if not (isinstance(info, dict) and "python" in info and "pickle-protocol" in info):
        return "its first message is not a Dask handshake"
    return None


def probe(address: str, timeout: float | None = None) -> None:
    """Refuse ``address`` unless a Dask scheduler answers there within ``timeout`` seconds."""
    timeout = PROBE_TIMEOUT if timeout is None else timeout
    host, port = parse_address(address)
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        raise _refuse(address, f"no connection within {timeout:g} s; check the address and that the "
                      "scheduler runs (dask scheduler)") from None
    except OSError as exc:
        raise _refuse(address, f"cannot connect ({exc.strerror or exc}); check the address and that the "
                      "scheduler runs (dask scheduler)") from None
    not_dask = "is this a Dask scheduler? give the address `dask scheduler` prints, " + ACCEPTED
    with sock:
        try:
            (size,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
            if not 16 <= size <= MAX_HANDSHAKE:
                raise _refuse(address, f"the peer announced a first message of {size} bytes, where a Dask "
                              f"scheduler's handshake is under {MAX_HANDSHAKE}; {not_dask}")
            problem = _handshake_problem(_recv_exactly(sock, size, deadline))
        except TimeoutError:
            raise _refuse(address, f"the peer accepted the connection but sent no Dask handshake within "
                          f"{timeout:g} s; {not_dask}") from None
        except OSError as exc:
            raise _refuse(address, f"the connection failed during the handshake ({exc.strerror or exc}); "
                          f"{not_dask}") from None
    if problem is not None:
        raise _refuse(address, f"{problem}; {not_dask}")


def connect(address: str, *, probe_timeout: float | None = None, timeout: float | None = None) -> Any:
    """A ``dask.distributed.Client`` of the scheduler at ``address``; every failure is one line.

    Parameters
    ----------
    address : str
        ``tcp://HOST:PORT`` or ``HOST:PORT``.
    probe_timeout : float, optional
        Seconds for the raw probe's connect and handshake (default :data:`PROBE_TIMEOUT`).
    timeout : float, optional
        Seconds for Dask's client to connect and register (default :data:`CONNECT_TIMEOUT`).

    Raises
    ------
    SpecError
        On ``--scheduler``: a malformed address or scheme, nobody there, a peer that is not a
        Dask scheduler, or no answer in time.
    """
    try:
        from dask.distributed import Client
    except ImportError:         # pragma: no cover - dask is in the test extras
        raise SpecError("--scheduler needs Dask distributed: pip install 'synth[campaign]'", field=FIELD) from None
    host, port = parse_address(address)
    probe(address, probe_timeout)
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    url = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"

    class _Bounded(Client):
        # Client.__init__ calls start(timeout=...); Dask bounds its connect by that timeout but
        # not the peer's handshake. sync()'s callback_timeout bounds the whole start.
        def start(self, **kwargs: Any) -> None:
            super().start(callback_timeout=timeout, **kwargs)

    _Bounded.__name__ = "Client"        # the scheduler's log names clients by their class

    # Dask's own deadline is not enough: when its start times out, the half-built client's
    # close (run by its __del__) waits again, and under load that wait was seen to outlast a 60 s
    # deadline. So the client is built on a thread of its own and waited for with a hard
    # deadline; a failed client is dropped (and closed) on that thread, never on the caller's.
    box: dict[str, Any] = {}
    done = threading.Event()

    def build() -> None:
        try:
            client = _Bounded(url, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - the peer is untrusted: any failure of Dask is one line
            box["error"] = (str(exc).splitlines() or [""])[0][:200] or type(exc).__name__
            done.set()
            return                 # the failed client is released here, on this thread
        box["client"] = client
        done.set()

    threading.Thread(target=build, name="synth-dask-connect", daemon=True).start()
    if done.wait(timeout + CLOSE_GRACE) and "client" in box:
        return box["client"]
    first = box.get("error", "no answer")
    raise _refuse(address, f"Dask's client could not connect within {timeout:g} s ({first}); check that "
                  f"a Dask scheduler of a compatible version runs there, at {ACCEPTED}")
