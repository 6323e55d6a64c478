"""Where the virtual rig listens.

`open_rig_port('pty' | 'udp://HOST:PORT')` opens the rig's end of a link:

    pty            a pseudo-terminal pair: the rig serves on the master (`PtyLink`), the host
                   opens the slave's path (/dev/pts/N, the link's `address`) like a serial port
    udp://H:P      a UDP socket bound there (P = 0: a free port); the address holds the port
                   actually bound. Only a loopback address unless `allow_remote`.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import struct
import termios
import time
import tty

from rdip.link.transport import FdLink, Link, LinkError, UdpLink, parse_address

DRAIN = 1.0  # s: how long closing a pty waits for the host to read the last frames
FLIP = 0.02  # s: time for the kernel to move written bytes to the slave's input queue


class PtyLink(FdLink):
    """The rig's end of a pseudo-terminal. The slave stays open here as well, so the master
    never reads EIO while no host has it open (before the host comes, or after it left), and
    the master is non-blocking, so a host that stops reading cannot stall the rig: a frame
    that does not fit into the terminal's buffer is dropped (counted in `dropped`), as a USB
    device drops what its host does not collect."""

    def __init__(self):
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line editing: the bytes pass as they are
        os.set_blocking(master, False)
        super().__init__(master, os.ttyname(slave))
        self._slave = slave
        self.dropped = 0

    def _write(self, frame: bytes) -> None:
        view = memoryview(frame)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                # The rest of the frame is lost; the host's deframer drops the torn frame at
                # the next delimiter.
                self.dropped += 1
                return
            view = view[n:]

    def unread(self) -> int:
        """Bytes the rig wrote that the host has not read yet (the slave's input queue)."""
        try:
            return struct.unpack("i", fcntl.ioctl(self._slave, termios.FIONREAD, b"\0" * 4))[0]
        except OSError:
            return 0

    def close(self, drain: float = DRAIN) -> None:
        """Close both ends once the host has read what was sent (at most `drain` s): closing
        the master hangs the terminal up, and a host reading after that gets EIO, not the
        last SAMPLE."""
        if self.fd < 0:
            return  # closed already (never close a number the system may have handed out anew)
        end = time.monotonic() + drain
        # The kernel moves written bytes to the slave's queue a moment later (a work queue):
        # wait for that before trusting an empty queue.
        time.sleep(FLIP)
        while self.unread() and time.monotonic() < end:
            time.sleep(0.002)
        for fd in (self.fd, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self.fd = self._slave = -1


def open_rig_port(port: str, allow_remote: bool = False) -> Link:
    """The rig's end of a link (see the module docstring); LinkError naming what is wrong."""
    if port == "pty":
        try:
            return PtyLink()
        except OSError as e:
            raise LinkError(f"cannot create a pseudo-terminal ({e.strerror or e})") from None
    a = parse_address(port)
    if a.kind != "udp":
        raise LinkError(f"{port}: expected 'pty' or udp://HOST:PORT")
    if not allow_remote and not a.loopback:
        raise LinkError(
            f"{port}: not a loopback address; the virtual rig listens on 127.0.0.1 unless "
            "--allow-remote is given"
        )
    return UdpLink.bind(a.host, a.port)
