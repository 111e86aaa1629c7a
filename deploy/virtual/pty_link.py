"""One pseudo-terminal standing in for a serial device (the virtual chair's side of the cable).

``PtyLink(name, directory)`` opens a pty pair (``os.openpty``), puts the slave in raw mode (no echo,
no line editing: the bytes pass as on a real serial line) and links ``directory/name`` to the slave
(``/dev/pts/N``), so a driver opens that path with pyserial like a ``/dev/ttyUSB0``. The link owns the
master: :meth:`read` takes what the host wrote, :meth:`write` sends device bytes to the host.

:meth:`pull` models the USB adapter being unplugged (the master is closed: the host's reads fail with
EIO, its writes are lost; the path disappears) and :meth:`restore` plugs it back (a new pty, the same
path, as a udev symlink would). The link keeps its own fd on the slave, so the pty lives on while the
host closes and reopens it, and :meth:`host_pending` (FIONREAD on that fd) says how many bytes are
waiting for the host: the lock-step mode waits on it until what was written has been delivered (a pty
moves bytes to the other side asynchronously, in the kernel's tty work queue).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import select
import struct
import termios
import time
import tty
from pathlib import Path

log = logging.getLogger(__name__)

TTY_BUFFER_BYTES = 4095
"""At most this many bytes wait in a tty's line discipline for the reader (N_TTY_BUF_SIZE - 1)."""


_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200, 500000)
    if hasattr(termios, f"B{b}")
}
"""termios speed constant -> baud."""


class PtyLink:
    """A named pty whose slave path ``path`` a serial driver opens (module doc)."""

    def __init__(self, name: str, directory: str | Path):
        self.name = name
        self.path = Path(directory) / name
        self.master: int | None = None
        self._slave: int | None = None
        self.slave_name = ""
        self.written = 0
        """Bytes written to the host since construction."""
        self.dropped = 0
        """Bytes lost because the host did not read (buffer full) or the link was pulled."""
        self._open()

    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave, termios.TCSANOW)
        os.set_blocking(master, False)
        self.master, self._slave = master, slave
        self.slave_name = os.ttyname(slave)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self.path.symlink_to(self.slave_name)
        log.info("%s: %s -> %s", self.name, self.path, self.slave_name)

    @property
    def connected(self) -> bool:
        return self.master is not None

    def fileno(self) -> int:
        if self.master is None:
            raise OSError(errno.EBADF, f"{self.name}: link pulled")
        return self.master

    def read(self) -> bytes:
        """Everything the host has written so far (b"" when none or pulled)."""
        if self.master is None:
            return b""
        chunks = []
        while True:
            try:
                data = os.read(self.master, 65536)
            except BlockingIOError:
                break
            except OSError as exc:  # EIO: no slave fd open (cannot happen while we hold one)
                if exc.errno != errno.EIO:
                    raise
                break
            if not data:
                break
            chunks.append(data)
        return b"".join(chunks)

    def write(self, data: bytes) -> int:
        """Send ``data`` to the host; bytes that do not fit (host not reading) are dropped and counted."""
        if not data:
            return 0
        if self.master is None:
            self.dropped += len(data)
            return 0
        sent = 0
        view = memoryview(data)
        while sent < len(data):
            try:
                n = os.write(self.master, view[sent:])
            except BlockingIOError:
                break
            if n <= 0:
                break
            sent += n
        self.written += sent
        self.dropped += len(data) - sent
        return sent

    def host_baud(self) -> int | None:
        """The baud rate the host set on its side of the pty (termios of the slave), None if unknown."""
        if self._slave is None:
            return None
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except termios.error:
            return None
        return _SPEEDS.get(speed)

    def host_pending(self) -> int:
        """Bytes delivered to the host side and not yet read by it (FIONREAD on the slave)."""
        if self._slave is None:
            return 0
        buf = fcntl.ioctl(self._slave, termios.FIONREAD, struct.pack("i", 0))
        return struct.unpack("i", buf)[0]

    def wait_delivered(self, expected: int, timeout_s: float = 0.25) -> bool:
        """Wait until ``expected`` bytes (capped by the tty buffer) wait for the host; True if so."""
        target = min(expected, TTY_BUFFER_BYTES)
        deadline = time.monotonic() + timeout_s
        while self.host_pending() < target:
            if time.monotonic() > deadline:
                log.debug(
                    "%s: %d of %d bytes delivered after %.2f s", self.name, self.host_pending(), target, timeout_s
                )
                return False
            time.sleep(0.0002)
        return True

    def wait_readable(self, timeout_s: float) -> bool:
        """Wait until the host has written something (or ``timeout_s``); True if readable."""
        if self.master is None:
            return False
        ready, _, _ = select.select([self.master], [], [], max(0.0, timeout_s))
        return bool(ready)

    def pull(self) -> None:
        """Unplug: close both ends and remove the path (the host's next read fails)."""
        for fd in (self.master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self._slave = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        log.info("%s: pulled", self.name)

    def restore(self) -> None:
        """Plug back in: a fresh pty behind the same path."""
        if self.master is None:
            self._open()
            log.info("%s: restored", self.name)

    def close(self) -> None:
        self.pull()


__all__ = ["TTY_BUFFER_BYTES", "PtyLink"]
