"""Is there a Dask scheduler at this address? Asked in a few seconds, before ``distributed.Client`` is made.

A Dask comm greets every new connection with a handshake message (a length-prefixed frame of
msgpack naming its ``compression``, ``python`` and ``pickle-protocol``). The probe connects with a
timeout and reads that greeting: a service that says nothing (an HTTP server, the dashboard on 8787
instead of the scheduler on 8786) or that sends other bytes is refused with one line, where
``Client`` would wait forever or try to allocate what a garbage length prefix asks for.
"""

from __future__ import annotations

import socket
import struct
import time
from urllib.parse import urlsplit

PROBE_SECONDS = 3.0
MAX_HANDSHAKE_BYTES = 1 << 16  # Dask's greeting is ~60 bytes
HANDSHAKE_KEYS = (b"compression", b"pickle-protocol")


# The comms a command-line run can reach a scheduler through, each a host and a port: tcp:// is probed for
# Dask's greeting, the others (encrypted, or websockets) only for a listener at the port — a closed port is
# then one line in seconds, where distributed.Client waits out its timeouts and complains again when collected.
SCHEMES = ("tcp", "tls", "ws", "wss")
SCHEMES_REFUSED = {
    "inproc": "an in-process scheduler lives inside one Python process, never one a command line can join",
    "ucx": "UCX comms are not supported (they need ucx-py and a UCX network; use tcp://)",
}


class NotAScheduler(ConnectionError):
    """No Dask scheduler answers at the address: one line that says what was found instead."""


def split_address(address: str) -> tuple[str, str, int | None]:
    """``tcp://host:port`` (or ``host:port``) → (scheme, host, port); ValueError for a malformed address."""
    text = address.strip()
    if "://" not in text:
        text = "tcp://" + text
    parts = urlsplit(text)
    scheme = parts.scheme.lower()
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"malformed scheduler address {address!r}: the port must be a number 0…65535") from None
    if scheme not in SCHEMES:
        raise ValueError(f"scheduler address {address!r}: {SCHEMES_REFUSED.get(scheme, 'unknown scheme')} "
                         f"(expected tcp://HOST:PORT, or {', '.join(s + '://' for s in SCHEMES if s != 'tcp')})")
    if not parts.hostname or port is None:
        raise ValueError(f"malformed scheduler address {address!r} (expected {scheme}://HOST:PORT)")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ValueError(f"malformed scheduler address {address!r} (expected tcp://HOST:PORT)")
    return scheme, parts.hostname or "", port


def probe_scheduler(address: str, timeout: float = PROBE_SECONDS) -> None:
    """Return when a Dask comm greets us at ``address`` within ``timeout`` seconds.

    Plain ``tcp://`` addresses are probed for Dask's greeting; ``tls://``, ``ws://`` and ``wss://`` only for a
    listener at their port (the encrypted greeting is ``Client``'s to read).

    Raises
    ------
    ValueError
        A malformed address.
    NotAScheduler
        Nothing listens there, or what answers is not Dask (silence, or other bytes).
    """
    scheme, host, port = split_address(address)
    deadline = time.monotonic() + timeout
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise NotAScheduler(f"cannot reach the Dask scheduler at {address}: {reason}") from None
    if scheme != "tcp":
        sock.close()
        return
    data = b""
    try:
        with sock:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                sock.settimeout(left)
                try:
                    chunk = sock.recv(4096)
                except (TimeoutError, socket.timeout):
                    break
                except OSError as exc:
                    raise NotAScheduler(f"{address} is not a Dask scheduler (the connection failed: "
                                        f"{exc.strerror or exc})") from None
                if not chunk:
                    break
                data += chunk
                verdict = _judge(data)
                if verdict is True:
                    return
                if verdict is False:
                    break
    finally:
        pass
    if not data:
        raise NotAScheduler(f"{address} is not a Dask scheduler: it accepted the connection but sent no Dask "
                            f"handshake within {timeout:g} s (an HTTP server or the dashboard? the scheduler's "
                            "default port is 8786)")
    raise NotAScheduler(f"{address} is not a Dask scheduler: it answered with bytes that are not Dask's protocol "
                        f"({data[:16]!r}…)")


def _judge(data: bytes) -> bool | None:
    """True: a whole Dask greeting; False: not Dask; None: not enough bytes yet."""
    if len(data) < 16:
        return None
    total, frames = struct.unpack("<QQ", data[:16])
    if not (16 <= total + 8 <= MAX_HANDSHAKE_BYTES) or not (1 <= frames <= 16):
        return False
    if len(data) < 8 + total:
        return None
    return all(k in data[: 8 + total] for k in HANDSHAKE_KEYS)
