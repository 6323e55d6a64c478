"""Links that carry the protocol's frames (rdip.link.messages): a serial port (pyserial; a
pseudo-terminal for the virtual rig) and UDP datagrams.

`Link.recv(timeout)` returns the next message, None when nothing came within `timeout` [s], and
raises FrameError for a frame that is not a valid message (the caller counts it and decides).
Addresses: a device path (/dev/ttyACM0, /dev/pts/5) or `udp://HOST:PORT`.
"""

from __future__ import annotations

import ipaddress
import os
import select
import socket
import stat
import time
from dataclasses import dataclass

from rdip.core.errors import RdipError
from rdip.link import messages as m

BAUD = 2_000_000  # 39 bytes up and 18 down per sample, x 10 bits, x 1 kHz: 0.39 Mbit/s up
UDP_MAX = 512


class LinkError(RdipError):
    """The link could not be opened or was lost (names the address)."""


@dataclass(frozen=True)
class Address:
    """A parsed link address: kind 'serial' (path) or 'udp' (host, port)."""

    kind: str
    path: str = ""
    host: str = ""
    port: int = 0

    def __str__(self) -> str:
        return self.path if self.kind == "serial" else udp_text(self.host, self.port)

    @property
    def loopback(self) -> bool:
        """Every address the host name resolves to is a loopback (127.0.0.0/8, ::1)."""
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except OSError:
            return False
        return bool(infos) and all(ipaddress.ip_address(i[4][0]).is_loopback for i in infos)


def udp_text(host: str, port: int) -> str:
    """udp://HOST:PORT, an IPv6 literal in brackets."""
    return f"udp://[{host}]:{port}" if ":" in host else f"udp://{host}:{port}"


def _udp_socket(host: str, port: int, what: str) -> tuple[socket.socket, tuple]:
    """A UDP socket of the family `host` resolves to (IPv4 or IPv6) and the address to use."""
    try:
        family, _, _, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
    except socket.gaierror as e:
        raise LinkError(f"{udp_text(host, port)}: cannot {what} ({e.strerror or e})") from None
    return socket.socket(family, socket.SOCK_DGRAM), addr


def parse_address(text: str) -> Address:
    """'udp://HOST:PORT' or a device path -> Address; LinkError naming what is wrong."""
    if text.startswith("udp://"):
        host, sep, port = text[len("udp://") :].rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise LinkError(f"{text}: expected udp://HOST:PORT with PORT in 0..65535")
        return Address("udp", host=host.strip("[]"), port=int(port))
    if "://" in text:
        raise LinkError(f"{text}: expected a device path or udp://HOST:PORT")
    if not text:
        raise LinkError("the link address is empty: expected a device path or udp://HOST:PORT")
    return Address("serial", path=text)


def check_reachable(a: Address) -> None:
    """Before any work: a serial address must be a character device (a serial port, a
    pseudo-terminal), a UDP host must resolve. LinkError naming the address otherwise."""
    if a.kind == "serial":
        try:
            mode = os.stat(a.path).st_mode
        except FileNotFoundError:
            raise LinkError(f"{a.path}: no such device (expected a serial port or a pty)") from None
        except OSError as e:
            raise LinkError(f"{a.path}: cannot be opened ({e.strerror})") from None
        if not stat.S_ISCHR(mode):
            what = (
                "a folder"
                if stat.S_ISDIR(mode)
                else "a regular file"
                if stat.S_ISREG(mode)
                else "not a device"
            )
            raise LinkError(f"{a.path}: is {what}, not a serial device (a character device)")
        if a.path in ("/dev/null", "/dev/zero", "/dev/full", "/dev/random", "/dev/urandom"):
            raise LinkError(f"{a.path}: is not a serial device")
        return
    try:
        socket.getaddrinfo(a.host, a.port, type=socket.SOCK_DGRAM)
    except socket.gaierror as e:
        raise LinkError(f"{a}: the host does not resolve ({e.strerror or e})") from None


class _Deframer:
    """Splits a byte stream at 0x00 delimiters; bytes before the first delimiter after opening
    are a partial frame and dropped."""

    def __init__(self):
        self._buf = bytearray()
        self._synced = False
        self.frames: list[bytes] = []

    def feed(self, data: bytes) -> None:
        self._buf += data
        while True:
            i = self._buf.find(0)
            if i < 0:
                if len(self._buf) > 4 * m.MAX_FRAME:  # a run without delimiters: garbage
                    self._buf.clear()
                return
            frame = bytes(self._buf[:i])
            del self._buf[: i + 1]
            if self._synced and frame:
                self.frames.append(frame)
            self._synced = True


class Link:
    """Base of every link: framing, counters (frames_sent, frames_received, bytes_*)."""

    address: str = ""

    def __init__(self):
        self.frames_sent = 0
        self.frames_received = 0

    def send(self, msg: m.Message) -> None:
        self.send_bytes(m.pack(msg))

    def send_bytes(self, frame: bytes) -> None:
        self._write(frame)
        self.frames_sent += 1

    def recv(self, timeout: float) -> m.Message | None:
        raw = self.recv_frame(timeout)
        if raw is None:
            return None
        return m.unpack(m.decode_frame(raw))

    def recv_frame(self, timeout: float) -> bytes | None:
        """The next frame's bytes (no delimiter), or None after `timeout` [s]."""
        raise NotImplementedError

    def waiting(self) -> bool:
        """Is more input already there (a frame, or bytes of one)? Never blocks."""
        raise NotImplementedError

    def _write(self, frame: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _StreamLink(Link):
    """Frames over a byte stream; subclasses give `_read_some(timeout)` and `_write`."""

    def __init__(self):
        super().__init__()
        self._deframer = _Deframer()
        self._deframer._synced = True  # both ends start on a fresh stream

    def recv_frame(self, timeout: float) -> bytes | None:
        deadline = time.monotonic() + max(timeout, 0.0)
        while not self._deframer.frames:
            left = deadline - time.monotonic()
            data = self._read_some(max(left, 0.0))
            if data:
                self._deframer.feed(data)
            elif left <= 0:
                return None
        self.frames_received += 1
        return self._deframer.frames.pop(0)

    def _read_some(self, timeout: float) -> bytes:
        raise NotImplementedError

    def waiting(self) -> bool:
        return bool(self._deframer.frames) or bool(select.select([self._fileno()], [], [], 0)[0])

    def _fileno(self) -> int:
        raise NotImplementedError


class FdLink(_StreamLink):
    """Frames over a file descriptor (the virtual rig's side of a pseudo-terminal)."""

    def __init__(self, fd: int, address: str = ""):
        super().__init__()
        self.fd = fd
        self.address = address

    def _fileno(self) -> int:
        return self.fd

    def _read_some(self, timeout: float) -> bytes:
        r, _, _ = select.select([self.fd], [], [], timeout)
        if not r:
            return b""
        try:
            data = os.read(self.fd, 4096)
        except OSError as e:  # EIO: the other end closed the terminal
            raise LinkError(f"{self.address}: the link was closed ({e.strerror})") from None
        if not data:
            raise LinkError(f"{self.address}: the link was closed")
        return data

    def _write(self, frame: bytes) -> None:
        view = memoryview(frame)
        while view:
            n = os.write(self.fd, view)
            view = view[n:]


class SerialLink(_StreamLink):
    """Frames over a serial port (pyserial): a USB CDC device, a UART, a pseudo-terminal."""

    def __init__(self, path: str, baud: int = BAUD):
        super().__init__()
        import serial

        self.address = path
        try:
            self._port = serial.Serial(path, baudrate=baud, timeout=0, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as e:
            raise LinkError(f"{path}: cannot open the serial port ({e})") from None

    def _fileno(self) -> int:
        return self._port.fileno()

    def _read_some(self, timeout: float) -> bytes:
        import serial

        try:
            r, _, _ = select.select([self._port.fileno()], [], [], timeout)
            if not r:
                return b""
            data = self._port.read(self._port.in_waiting or 1)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"{self.address}: the serial link was lost ({e})") from None
        return data

    def _write(self, frame: bytes) -> None:
        import serial

        try:
            self._port.write(frame)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"{self.address}: the serial link was lost ({e})") from None

    def close(self) -> None:
        self._port.close()


class UdpLink(Link):
    """One frame per datagram. The host `connect`s to the rig; the rig `bind`s and answers the
    first peer that sends it a frame (and only that peer)."""

    def __init__(self, sock: socket.socket, peer: tuple | None, address: str):
        super().__init__()
        self._sock = sock
        self.peer = peer
        self._connected = peer is not None
        self.address = address

    @classmethod
    def connect(cls, host: str, port: int) -> UdpLink:
        """The host's end: a socket connected to the rig at host:port."""
        sock, peer = cls._open(host, port, "open", "connect")
        return cls(sock, peer, udp_text(host, port))

    @classmethod
    def bind(cls, host: str, port: int) -> UdpLink:
        """The rig's end: a socket listening on host:port (0: any free port)."""
        sock, _ = cls._open(host, port, "listen", "bind")
        host, port = sock.getsockname()[:2]
        return cls(sock, None, udp_text(host, port))

    @staticmethod
    def _open(host: str, port: int, verb: str, call: str):
        sock, addr = _udp_socket(host, port, verb)
        try:
            getattr(sock, call)(addr)
        except OSError as e:
            sock.close()
            raise LinkError(f"{udp_text(host, port)}: cannot {verb} ({e.strerror or e})") from None
        return sock, addr

    def waiting(self) -> bool:
        return bool(select.select([self._sock], [], [], 0)[0])

    def recv_frame(self, timeout: float) -> bytes | None:
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            left = max(deadline - time.monotonic(), 0.0)
            r, _, _ = select.select([self._sock], [], [], left)
            if not r:
                return None
            try:
                data, sender = self._sock.recvfrom(UDP_MAX)
            except ConnectionRefusedError:
                raise LinkError(f"{self.address}: nobody listens there") from None
            except OSError as e:
                raise LinkError(f"{self.address}: the link was lost ({e.strerror})") from None
            if self.peer is None:
                self.peer = sender
            elif sender != self.peer:
                continue  # another sender: not our host
            self.frames_received += 1
            return data[:-1] if data.endswith(b"\x00") else data

    def _write(self, frame: bytes) -> None:
        if self.peer is None:
            return  # nobody to answer yet
        try:
            if self._connected:
                self._sock.send(frame)
            else:
                self._sock.sendto(frame, self.peer)
        except ConnectionRefusedError:
            raise LinkError(f"{self.address}: nobody listens there") from None
        except OSError as e:
            raise LinkError(f"{self.address}: the link was lost ({e.strerror})") from None

    def close(self) -> None:
        self._sock.close()


def open_host_link(text: str) -> Link:
    """The host's end of a link: a serial device or udp://HOST:PORT."""
    a = parse_address(text)
    if a.kind == "udp":
        if a.port == 0:
            raise LinkError(f"{text}: the rig's UDP port must be given (not 0)")
        return UdpLink.connect(a.host, a.port)
    if not os.path.exists(a.path):
        raise LinkError(f"{a.path}: no such device (expected a serial port or udp://HOST:PORT)")
    return SerialLink(a.path)
