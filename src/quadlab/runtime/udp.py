"""A small UDP endpoint for the flight programs (the only socket code of the runtime).

Every program of ``quadlab fly`` (sitl, onboard, ground) talks to its peers through one or more
:class:`UdpEndpoint` objects: one bound socket that receives on its own port and sends to any peer.
The endpoint knows nothing about the packet formats (``quadlab.flight.wire``); it moves bytes,
counts them and, when given a decoder, counts the datagrams the decoder rejects as *bad*.

Binding defaults to ``127.0.0.1`` (loopback): a flight program reaches another machine only when
its user asks for it with ``--bind``.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["DEFAULT_BIND", "MAX_DATAGRAM", "LinkCounters", "UdpEndpoint", "parse_hostport"]

DEFAULT_BIND = "127.0.0.1"
#: Largest datagram read (bytes). Our packets are < 400 B; a QTM frame with a few bodies < 1 kB.
MAX_DATAGRAM = 65_535


@dataclass
class LinkCounters:
    """Packet counters of one endpoint (monotone, since its creation).

    Attributes
    ----------
    sent : int
        Datagrams handed to the kernel by :meth:`UdpEndpoint.send`.
    received : int
        Datagrams read from the socket (good or bad).
    bad : int
        Datagrams the decoder rejected (``ValueError``, e.g. ``wire.WireError``).
    send_errors : int
        ``send`` calls the kernel refused (e.g. ``ECONNREFUSED`` after an ICMP port-unreachable:
        the peer is not listening yet or is dead). Never raised to the caller.
    """

    sent: int = 0
    received: int = 0
    bad: int = 0
    send_errors: int = 0

    def to_dict(self) -> dict[str, int]:
        return {
            "sent": self.sent,
            "received": self.received,
            "bad": self.bad,
            "send_errors": self.send_errors,
        }


def parse_hostport(text: str, option: str = "address") -> tuple[str, int]:
    """Parse ``HOST:PORT`` (or ``PORT`` alone, host 127.0.0.1).

    Raises
    ------
    ValueError
        Naming ``option`` and the expected form when the text is malformed or the port is not in
        1..65535.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_BIND, text
    host = host.strip("[]") or DEFAULT_BIND
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"{option}: expected HOST:PORT, got {text!r}") from None
    if not 1 <= port <= 65_535:
        raise ValueError(f"{option}: port must be in 1..65535, got {port}")
    return host, port


class UdpEndpoint:
    """One bound, non-blocking UDP socket.

    Parameters
    ----------
    port : int
        Local port to bind; 0 lets the kernel choose a free one (read it back from :attr:`port`).
    bind : str
        Local address (default 127.0.0.1).
    peer : tuple[str, int] | None
        Default destination of :meth:`send`.
    decoder : callable, optional
        ``decoder(bytes) -> object``; a ``ValueError`` from it counts the datagram as bad and
        drops it. Without a decoder, the raw bytes are returned.

    Notes
    -----
    Use as a context manager (``with UdpEndpoint(...) as ep:``) or call :meth:`close`.
    """

    def __init__(
        self,
        port: int = 0,
        bind: str = DEFAULT_BIND,
        peer: tuple[str, int] | None = None,
        decoder: Callable[[bytes], Any] | None = None,
    ) -> None:
        family = socket.AF_INET6 if ":" in bind else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((bind, int(port)))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)
        self.peer = peer
        self.decoder = decoder
        self.counters = LinkCounters()
        self._closed = False

    # -- properties -----------------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The bound local port."""
        return int(self._sock.getsockname()[1])

    @property
    def address(self) -> tuple[str, int]:
        """The bound local ``(host, port)``."""
        name = self._sock.getsockname()
        return str(name[0]), int(name[1])

    @property
    def closed(self) -> bool:
        return self._closed

    def fileno(self) -> int:
        return self._sock.fileno()

    # -- I/O ------------------------------------------------------------------------------------
    def send(self, data: bytes, peer: tuple[str, int] | None = None) -> bool:
        """Send one datagram to ``peer`` (default: :attr:`peer`); False if the kernel refused it."""
        dest = peer if peer is not None else self.peer
        if dest is None:
            raise ValueError("send: no peer given and no default peer set")
        try:
            self._sock.sendto(data, dest)
        except OSError:
            # ECONNREFUSED (ICMP from a port nobody listens on), ENOBUFS, EAGAIN: UDP is lossy and
            # the protocol above counts the loss; never let a dead peer crash the sender.
            self.counters.send_errors += 1
            return False
        self.counters.sent += 1
        return True

    def _recv_one(self) -> tuple[bool, Any, tuple[str, int] | None]:
        """Read one datagram: (got_something, decoded_or_None_if_bad, sender)."""
        try:
            data, sender = self._sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return False, None, None
        except ConnectionRefusedError:
            # Linux reports an earlier ICMP port-unreachable on the next recv; not a datagram.
            return True, None, None
        self.counters.received += 1
        if self.decoder is None:
            return True, data, sender
        try:
            return True, self.decoder(data), sender
        except ValueError:
            self.counters.bad += 1
            return True, None, sender

    def drain(self, limit: int = 10_000) -> list[Any]:
        """Read every datagram waiting now (non-blocking); bad ones are counted and dropped.

        Parameters
        ----------
        limit : int
            Upper bound on datagrams read in one call (keeps a flooded loop bounded).
        """
        out: list[Any] = []
        for _ in range(limit):
            got, item, _sender = self._recv_one()
            if not got:
                break
            if item is not None:
                out.append(item)
        return out

    def wait_for(
        self,
        # Callable[..., bool]: the loops bind the period with a default, ``lambda p, k=k: ...``
        predicate: Callable[..., bool],
        timeout_s: float,
        on_other: Callable[[Any], None] | None = None,
    ) -> Any | None:
        """Block until a datagram satisfying ``predicate`` arrives, at most ``timeout_s`` seconds.

        Datagrams that do not match are passed to ``on_other`` (if given) and otherwise dropped.
        Returns the matching (decoded) datagram, or None on timeout.
        """
        deadline = time.perf_counter() + max(0.0, float(timeout_s))
        while True:
            while True:
                got, item, _sender = self._recv_one()
                if not got:
                    break
                if item is None:
                    continue
                if predicate(item):
                    return item
                if on_other is not None:
                    on_other(item)
            remaining = deadline - time.perf_counter()
            if remaining <= 0.0:
                return None
            select.select([self._sock], [], [], remaining)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            with contextlib.suppress(OSError):
                self._sock.close()

    def __enter__(self) -> UdpEndpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - safety net only
        with contextlib.suppress(Exception):
            self.close()


#: Linux's ephemeral port range (``ip_local_port_range``): where the kernel picks the port of a
#: socket bound to port 0 or sending unbound.
_EPHEMERAL_RANGE_FILE = "/proc/sys/net/ipv4/ip_local_port_range"
#: Lowest port :func:`free_udp_ports` draws from below the ephemeral range (the flight links'
#: defaults, 6000, 6001 and 9091, are far below it).
_DRAW_FROM = 20000


def _ephemeral_low() -> int | None:
    try:
        with open(_EPHEMERAL_RANGE_FILE) as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def free_udp_ports(n: int, bind: str = DEFAULT_BIND) -> list[int]:
    """Return ``n`` distinct UDP ports free on ``bind`` now (bound and released at once).

    They are drawn at random below the kernel's ephemeral range, where no socket bound to port 0
    or sending unbound is ever given a port: a port from that range, free here, could be taken
    before a child bound it, seconds later, after its imports (seen once in CI, "Address already
    in use" in the fault matrix). Where the range cannot be read or leaves too little room, the
    kernel picks (port 0). A child that still cannot bind reports it.
    """
    import random

    family = socket.AF_INET6 if ":" in bind else socket.AF_INET
    low = _ephemeral_low()
    pool = range(_DRAW_FROM, low) if low is not None and low - _DRAW_FROM >= 100 * n else None
    draws = random.sample(pool, min(len(pool), 20 * n)) if pool is not None else []
    socks: list[socket.socket] = []
    try:
        for port in draws:
            if len(socks) == n:
                break
            s = socket.socket(family, socket.SOCK_DGRAM)
            try:
                s.bind((bind, port))
            except OSError:
                s.close()
                continue
            socks.append(s)
        while len(socks) < n:
            s = socket.socket(family, socket.SOCK_DGRAM)
            s.bind((bind, 0))
            socks.append(s)
        return [int(s.getsockname()[1]) for s in socks]
    finally:
        for s in socks:
            s.close()


__all__ += ["free_udp_ports"]
