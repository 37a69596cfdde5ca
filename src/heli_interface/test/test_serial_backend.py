"""SerialLink: read and write errors reach on_error (the fail-safe's link-error trigger), reopen with backoff (no ROS)."""

from __future__ import annotations

from heli_interface.serial_backend import SerialLink


class FakeSerial:
    """A pyserial-like port whose reads / writes fail on demand."""

    def __init__(self, data: bytes = b"") -> None:
        self.data = bytearray(data)
        self.fail_read = False
        self.fail_write = False
        self.written: list[bytes] = []
        self.closed = False

    def reset_input_buffer(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        if self.fail_read:
            raise OSError(5, "Input/output error")
        return len(self.data)

    def read(self, n: int) -> bytes:
        out, self.data[:] = bytes(self.data[:n]), self.data[n:]
        return out

    def write(self, b: bytes) -> int:
        if self.fail_write:
            raise OSError(5, "write failed")
        self.written.append(b)
        return len(b)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


def make(ports: list[FakeSerial], t: list[int]) -> tuple[SerialLink, list[str]]:
    errors: list[str] = []
    link = SerialLink("/dev/fake", factory=lambda *_: ports.pop(0), clock=lambda: t[0])
    link.on_error = errors.append
    return link, errors


def test_read_error_reports_once_then_reopens_after_backoff():
    p1, p2 = FakeSerial(b"1,2,3,4,5,6,7,8,9\n"), FakeSerial(b"9,8,7,6,5,4,3,2,1\n")
    t = [0]
    link, errors = make([p1, p2], t)
    reopened: list[bool] = []
    link.on_reopen = lambda: reopened.append(True)
    assert [ln.data for ln in link.poll()] == [b"1,2,3,4,5,6,7,8,9"]
    p1.fail_read = True
    assert link.poll() == [] and not link.is_open and p1.closed
    assert len(errors) == 1 and "lost" in errors[0] and link.events["disconnects"] == 1
    assert link.poll() == [] and not link.is_open  # backoff not over: no reopen, no second error
    t[0] += int(0.06e9)
    assert [ln.data for ln in link.poll()] == [b"9,8,7,6,5,4,3,2,1"] and reopened == [True]
    assert len(errors) == 1


def test_write_error_is_reported_and_a_closed_port_drops_the_line():
    p = FakeSerial()
    t = [0]
    link, errors = make([p], t)
    assert link.try_open()
    assert link.write_line(b"00.0050.0050.0050.0050.00\n") and p.written
    p.fail_write = True
    assert not link.write_line(b"x\n")
    assert link.events["tx_errors"] == 1 and len(errors) == 1 and "write failed" in errors[0]
    link.close()
    assert not link.write_line(b"y\n") and link.events["tx_dropped"] == 1 and len(errors) == 1
