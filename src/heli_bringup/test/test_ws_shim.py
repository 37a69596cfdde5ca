"""heli_bringup.ws_shim: the handshake rewrite, the frame scanner, and the proxy in this process
in front of a stand-in upstream (a real socket pair; the real SDK: tests/test_heli_bringup_live_view.py)."""

from __future__ import annotations

import asyncio
import os
import socket
import struct
import threading

import pytest

from heli_bringup import ws_shim as W

REQ = (b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
       b"Sec-WebSocket-Protocol: %s\r\n\r\n")


def frame(payload: bytes, opcode: int = 1, fin: bool = True, mask: bool = False) -> bytes:
    n = len(payload)
    b1 = (0x80 if mask else 0) | (n if n < 126 else 126 if n < 65536 else 127)
    ext = b"" if n < 126 else struct.pack("!H", n) if n < 65536 else struct.pack("!Q", n)
    return bytes([(0x80 if fin else 0) | opcode, b1]) + ext + (b"\0\0\0\0" if mask else b"") + payload


@pytest.mark.parametrize(("offer", "sent", "alias"), [
    (b"foxglove.websocket.v1", [W.SDK_PROTOCOL], W.LEGACY_PROTOCOL),
    (b"foxglove.sdk.v1", [W.SDK_PROTOCOL], None),
    (b"foxglove.websocket.v1, foxglove.sdk.v1", [W.LEGACY_PROTOCOL, W.SDK_PROTOCOL], None),  # the SDK picks sdk.v1
    (b"graphql-ws", ["graphql-ws"], None),  # not ours: the SDK answers 400
])
def test_request_rewrite(offer: bytes, sent: list[str], alias: str | None) -> None:
    head, a = W.rewrite_request(REQ % offer)
    assert W.offered(head) == sent and a == alias
    assert head.endswith(b"\r\n\r\n") and b"Host: x" in head


def test_response_rewrite_names_what_the_client_asked_for() -> None:
    resp = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert W.rewrite_response(resp, None) == resp
    assert b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n" in W.rewrite_response(resp, W.LEGACY_PROTOCOL)
    assert W.status_code(resp) == 101 and W.status_code(b"HTTP/1.1 400 Bad Request\r\n\r\n") == 400


def test_scanner_follows_frames_split_anywhere() -> None:
    stream = frame(b"a" * 10) + frame(b"b" * 300) + frame(b"\x02" * 9, opcode=2) + frame(b"c" * 70_000)
    for cut in (1, 2, 3, 5, 13, 64, 4096):
        sc = W.FrameScanner()
        ends = []
        for i in range(0, len(stream), cut):
            assert sc.feed(stream[i:i + cut]) is None
            ends.append(sc.at_boundary)
        assert sc.at_boundary and ends[-1]


def test_scanner_refuses_a_message_over_the_limit_from_its_header() -> None:
    sc = W.FrameScanner(max_bytes=1000)
    assert sc.feed(frame(b"x" * 1000, mask=True)) is None  # at the limit: passes
    why = sc.feed(frame(b"x" * 200_000, mask=True)[:14])  # the header alone is enough
    assert why and "at least 200000 bytes" in why and "max_message_bytes (1000)" in why
    sc = W.FrameScanner(max_bytes=1000)  # fragments add up; a ping between them does not count
    assert sc.feed(frame(b"x" * 600, fin=False, mask=True) + frame(b"", opcode=9, mask=True)) is None
    assert "at least 1200 bytes" in (sc.feed(frame(b"y" * 600, opcode=0, mask=True)) or "")


def test_close_frame() -> None:
    f = W.close_frame(W.CLOSE_TOO_BIG, "r" * 500)
    assert f[0] == 0x88 and f[1] == 125 and struct.unpack("!H", f[2:4])[0] == 1009 and len(f) == 127


def test_proxy_renames_the_subprotocol_and_closes_an_oversized_client_with_1009() -> None:
    loop = asyncio.new_event_loop()

    async def upstream(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        head, _ = await W._read_head(r)
        assert W.offered(head) == [W.SDK_PROTOCOL]
        # the first frame comes with the handshake's answer (the scanner must count it)
        w.write(b"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n" + frame(b"h" * 300)[:100])
        await w.drain()
        await asyncio.sleep(0.2)
        w.write(frame(b"h" * 300)[100:] + frame(b"t" * 9, opcode=2))
        await w.drain()
        while await r.read(65536):
            pass

    srv = loop.run_until_complete(asyncio.start_server(upstream, "127.0.0.1", 0))
    threading.Thread(target=loop.run_forever, daemon=True).start()
    events: list[tuple[str, str]] = []
    shim = W.Shim("127.0.0.1", 0, srv.sockets[0].getsockname()[1], 65536, lambda n, r: events.append((n, r)))
    try:
        with socket.create_connection(("127.0.0.1", shim.port), timeout=10) as s:
            s.sendall(REQ % b"foxglove.websocket.v1")
            s.sendall(frame(os.urandom(100_000), mask=True))  # during the server's first frame
            data = b""
            while chunk := s.recv(65536):
                data += chunk
        head, body = data.split(b"\r\n\r\n", 1)
        assert b"Sec-WebSocket-Protocol: foxglove.websocket.v1" in head
        sc = W.FrameScanner()  # whole frames, then the close frame at a boundary
        close = body.index(b"\x88")
        assert sc.feed(body[:close]) is None and sc.at_boundary
        assert struct.unpack("!H", body[close + 2:close + 4])[0] == 1009 and b"max_message_bytes (65536)" in body
        assert [n for n, _ in events] == ["legacy_subprotocol", "client_message_too_big"]
    finally:
        shim.stop()
        loop.call_soon_threadsafe(loop.stop)
