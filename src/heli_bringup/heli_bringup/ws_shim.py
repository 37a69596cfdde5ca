"""WebSocket handshake shim in front of live_view's Foxglove server (issue 21 items 2 and 9).

The pinned foxglove-sdk (0.30.3) accepts only the subprotocol ``foxglove.sdk.v1`` in its handshake
and answers HTTP 400 to a client that offers only ``foxglove.websocket.v1`` (Lichtblick before its
sdk.v1 support, older Foxglove clients; ros-foxglove-bridge #382), though the messages are the
same protocol. It has no option for either the name or a message size limit. So live_view serves
its public port through this TCP proxy; the SDK listens on a loopback port of its own.

Per connection:
- the upgrade request's ``Sec-WebSocket-Protocol``: a client offering ``foxglove.sdk.v1`` passes
  unchanged; one offering only ``foxglove.websocket.v1`` gets it rewritten to sdk.v1 on the way in
  and the server's answer rewritten back, so each client sees the name it asked for;
- after the handshake, bytes are piped both ways; the frame headers are read (not the payloads) so
  that a client message over ``max_bytes`` is refused as soon as its header announces it: the
  client gets the close frame 1009 (message too big) with the reason, the SDK never reads it.

Pure parts (:func:`rewrite_request`, :func:`rewrite_response`, :class:`FrameScanner`) have no I/O;
:class:`Shim` is the asyncio server on a thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import struct
import threading
from collections.abc import Callable

SDK_PROTOCOL = "foxglove.sdk.v1"  # the one name the pinned SDK's handshake accepts
LEGACY_PROTOCOL = "foxglove.websocket.v1"  # the same messages under the protocol's first name
PROTOCOLS = (SDK_PROTOCOL, LEGACY_PROTOCOL)
HEAD_MAX = 16384  # bytes of an HTTP request / response head
HANDSHAKE_TIMEOUT_S = 10.0
CLOSE_TOO_BIG = 1009  # RFC 6455 7.4.1: a message too big to process
_HEADER = b"sec-websocket-protocol:"


def _split_head(head: bytes) -> list[bytes]:
    return head[:-4].split(b"\r\n") if head.endswith(b"\r\n\r\n") else head.split(b"\r\n")


def offered(head: bytes) -> list[str]:
    """The subprotocols an upgrade request offers (every ``Sec-WebSocket-Protocol`` line)."""
    out: list[str] = []
    for line in _split_head(head)[1:]:
        if line.lower().startswith(_HEADER):
            out += [t.strip() for t in line[len(_HEADER):].decode("latin-1").split(",") if t.strip()]
    return out


def rewrite_request(head: bytes) -> tuple[bytes, str | None]:
    """(request head for the SDK, the name to answer with instead of sdk.v1 or None).

    Only ``foxglove.websocket.v1`` without sdk.v1 is rewritten; anything else goes as it is
    (the SDK answers it: 101 with sdk.v1, or 400)."""
    names = offered(head)
    if SDK_PROTOCOL in names or LEGACY_PROTOCOL not in names:
        return head, None
    lines = [ln for ln in _split_head(head) if not ln.lower().startswith(_HEADER)]
    lines.insert(1, b"Sec-WebSocket-Protocol: " + SDK_PROTOCOL.encode())
    return b"\r\n".join(lines) + b"\r\n\r\n", LEGACY_PROTOCOL


def rewrite_response(head: bytes, alias: str | None) -> bytes:
    """The SDK's answer with its ``Sec-WebSocket-Protocol: foxglove.sdk.v1`` named ``alias``."""
    if alias is None:
        return head
    lines = [b"Sec-WebSocket-Protocol: " + alias.encode() if ln.lower().startswith(_HEADER) else ln for ln in _split_head(head)]
    return b"\r\n".join(lines) + b"\r\n\r\n"


def status_code(head: bytes) -> int:
    """HTTP status of a response head (0 if unreadable)."""
    parts = _split_head(head)[0].split(b" ")
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else 0


def close_frame(code: int, reason: str) -> bytes:
    """An unmasked (server -> client) close frame with ``code`` and ``reason`` (cut to fit 125 bytes)."""
    payload = struct.pack("!H", code) + reason.encode()[:123]
    return bytes([0x88, len(payload)]) + payload


class FrameScanner:
    """Reads WebSocket frame headers in a byte stream (payloads are only counted, never copied):
    whether the stream is between frames, and the size of each message (its frames up to FIN).
    ``max_bytes`` > 0: :meth:`feed` returns the reason once a message would be larger."""

    def __init__(self, max_bytes: int = 0) -> None:
        self.max_bytes = max_bytes
        self._head = b""  # a frame header split across reads
        self._left = 0  # payload bytes of the current frame still to come
        self._message = 0  # bytes of the data message in progress (control frames apart)

    @property
    def at_boundary(self) -> bool:
        """True between frames (a frame may be inserted here)."""
        return self._left == 0 and not self._head

    def feed(self, data: bytes) -> str | None:
        """Advance over ``data``; the reason if a message is over ``max_bytes`` (then stop feeding)."""
        pos, n = 0, len(data)
        while pos < n:
            if self._left:
                take = min(self._left, n - pos)
                self._left -= take
                pos += take
                continue
            need = self._need(self._head + data[pos:pos + 14])
            if need is None or len(self._head) + n - pos < need:
                self._head += data[pos:]
                return None
            k = need - len(self._head)
            head, self._head = self._head + data[pos:pos + k], b""
            pos += k
            why = self._frame(head)
            if why:
                return why
        return None

    @staticmethod
    def _need(h: bytes) -> int | None:
        """Length of the frame header starting ``h`` (None: not enough bytes to tell)."""
        if len(h) < 2:
            return None
        ln = h[1] & 0x7F
        return 2 + (2 if ln == 126 else 8 if ln == 127 else 0) + (4 if h[1] & 0x80 else 0)

    def _frame(self, h: bytes) -> str | None:
        fin, opcode, ln = h[0] & 0x80, h[0] & 0x0F, h[1] & 0x7F
        if ln == 126:
            ln = struct.unpack("!H", h[2:4])[0]
        elif ln == 127:
            ln = struct.unpack("!Q", h[2:10])[0]
        self._left = ln
        if opcode & 0x8:  # control frame (close, ping, pong): not part of a message
            return None
        self._message = ln if opcode else self._message + ln  # a data frame starts a message, 0 continues it
        if self.max_bytes and self._message > self.max_bytes:
            return f"a client message of at least {self._message} bytes: over max_message_bytes ({self.max_bytes}), connection closed"
        if fin:
            self._message = 0
        return None


async def _discard(r: asyncio.StreamReader) -> None:
    """Read and drop until EOF."""
    while await r.read(65536):
        pass


async def _first_of(*coros) -> None:
    """Run ``coros`` until the first returns; cancel the others."""
    tasks = [asyncio.ensure_future(c) for c in coros]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


async def _read_head(reader: asyncio.StreamReader) -> tuple[bytes, bytes]:
    """(HTTP head up to and with its blank line, bytes read after it); ValueError if too long."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        chunk = await reader.read(4096)
        if not chunk:
            raise ValueError("connection closed in the handshake")
        buf += chunk
        if len(buf) > HEAD_MAX and b"\r\n\r\n" not in buf[:HEAD_MAX + 4]:
            raise ValueError(f"HTTP head over {HEAD_MAX} bytes")
    i = buf.index(b"\r\n\r\n") + 4
    return buf[:i], buf[i:]


class Shim:
    """The proxy: ``host:port`` (public) -> ``127.0.0.1:upstream_port`` (the SDK's server), on an
    asyncio loop in a daemon thread. ``on_event(name, reason)`` is called from that thread for
    ``legacy_subprotocol`` connections and ``client_message_too_big`` refusals."""

    def __init__(self, host: str, port: int, upstream_port: int, max_bytes: int,
                 on_event: Callable[[str, str], None] | None = None) -> None:
        self.upstream_port = upstream_port
        self.max_bytes = max_bytes
        self.on_event = on_event or (lambda _n, _r: None)
        self.loop = asyncio.new_event_loop()
        self._conns: set[asyncio.Task] = set()
        sock = socket.create_server((host, port), reuse_port=False)  # OSError (port in use) raised here, in the caller
        self.port = sock.getsockname()[1]
        self.server = self.loop.run_until_complete(asyncio.start_server(self._serve, sock=sock, limit=HEAD_MAX))
        self.thread = threading.Thread(target=self.loop.run_forever, name="live_view ws shim", daemon=True)
        self.thread.start()

    def stop(self) -> None:
        """Close the listener and every connection, stop the loop."""
        async def _stop() -> None:
            self.server.close()
            for t in list(self._conns):
                t.cancel()
            await asyncio.gather(*self._conns, return_exceptions=True)

        if self.loop.is_running():
            asyncio.run_coroutine_threadsafe(_stop(), self.loop).result(5.0)
            self.loop.call_soon_threadsafe(self.loop.stop)
            self.thread.join(5.0)

    async def _serve(self, cr: asyncio.StreamReader, cw: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._conns.add(task)
        uw: asyncio.StreamWriter | None = None
        try:
            head, rest = await asyncio.wait_for(_read_head(cr), HANDSHAKE_TIMEOUT_S)
            head, alias = rewrite_request(head)
            ur, uw = await asyncio.open_connection("127.0.0.1", self.upstream_port, limit=HEAD_MAX)
            uw.write(head)
            resp, resp_rest = await asyncio.wait_for(_read_head(ur), HANDSHAKE_TIMEOUT_S)
            cw.write(rewrite_response(resp, alias) + resp_rest)
            await cw.drain()
            if status_code(resp) != 101:  # not an upgrade (the SDK's 400): its answer, then EOF
                await _first_of(self._pipe(ur, cw, None), self._pipe(cr, uw, None, rest))
                return
            if alias:
                self.on_event("legacy_subprotocol", f"client {cw.get_extra_info('peername')} speaks {alias}")
            down = FrameScanner()
            down.feed(resp_rest)  # the first frames may have come with the handshake's answer
            await self._websocket(cr, cw, ur, uw, rest, down)
        except (TimeoutError, ValueError, OSError, asyncio.IncompleteReadError):
            pass
        finally:
            for w in (cw, uw):
                if w is not None:
                    w.close()
                    with contextlib.suppress(Exception):
                        await w.wait_closed()
            self._conns.discard(task)

    async def _pipe(self, r: asyncio.StreamReader, w: asyncio.StreamWriter, scanner: FrameScanner | None, first: bytes = b"") -> str | None:
        """Copy r -> w until EOF; with ``scanner``, stop at a message over the limit (its reason)."""
        data = first
        while True:
            if data:
                if scanner is not None:
                    why = scanner.feed(data)
                    if why:
                        return why
                w.write(data)
                await w.drain()  # back-pressure: a slow reader slows its writer, the SDK's backlog applies
            data = await r.read(65536)
            if not data:
                return None

    async def _websocket(self, cr: asyncio.StreamReader, cw: asyncio.StreamWriter, ur: asyncio.StreamReader,
                         uw: asyncio.StreamWriter, first: bytes, down: FrameScanner) -> None:
        """Both directions; a client message over the limit: close 1009 to the client at a frame boundary."""
        up = FrameScanner(self.max_bytes)
        boundary = asyncio.Event()
        too_big: list[str] = []

        async def to_client() -> None:
            while True:
                data = await ur.read(65536)
                if not data:
                    return
                if too_big:  # forward only to the end of the frame in progress, never a new one
                    if down.at_boundary:
                        return
                    data = _until_boundary(down, data)
                    cw.write(data)
                    if down.at_boundary:
                        boundary.set()
                        return
                    continue
                down.feed(data)
                cw.write(data)
                await cw.drain()

        down_task = asyncio.ensure_future(to_client())
        up_task = asyncio.ensure_future(self._pipe(cr, uw, up, first))
        try:
            done, _ = await asyncio.wait({down_task, up_task}, return_when=asyncio.FIRST_COMPLETED)
            if up_task in done and (why := up_task.result()):
                too_big.append(why)
                self.on_event("client_message_too_big", why)
                if not down.at_boundary:
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(boundary.wait(), 2.0)
                if down.at_boundary:
                    cw.write(close_frame(CLOSE_TOO_BIG, why))
                    await cw.drain()
                    # read (and drop) what the client still sends until it closes: a socket closed with
                    # unread bytes sends a reset, and the client would lose the close frame with it
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(_discard(cr), 2.0)
        finally:
            for t in (down_task, up_task):
                t.cancel()
            await asyncio.gather(down_task, up_task, return_exceptions=True)


def _until_boundary(scanner: FrameScanner, data: bytes) -> bytes:
    """The prefix of ``data`` that ends the frame ``scanner`` is in (all of it if the frame goes on)."""
    pos = 0
    while pos < len(data):
        take = min(scanner._left, len(data) - pos) if scanner._left else 1  # a split header: byte by byte
        scanner.feed(data[pos:pos + take])
        pos += take
        if scanner.at_boundary:
            return data[:pos]
    return data
