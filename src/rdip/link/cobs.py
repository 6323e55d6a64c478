"""Consistent Overhead Byte Stuffing (Cheshire & Baker 1999): a frame's bytes re-coded so that
they hold no 0x00, which then delimits frames on a byte stream (a serial line). Overhead: one
byte per started 254 bytes, plus the delimiter. Mirrored in C by rdip_link.c."""

from __future__ import annotations


class CobsError(ValueError):
    """Bytes that are not a COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """`data` (any bytes) -> its COBS encoding (no 0x00; the delimiter is not added)."""
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(enc: bytes) -> bytes:
    """The inverse of `cobs_encode`; CobsError on a 0x00 or a code running past the end."""
    out = bytearray()
    i, n = 0, len(enc)
    while i < n:
        code = enc[i]
        if code == 0:
            raise CobsError("a 0x00 inside a COBS frame")
        end = i + code
        if end > n:
            raise CobsError("a COBS code runs past the end of the frame")
        block = enc[i + 1 : end]
        if 0 in block:
            raise CobsError("a 0x00 inside a COBS frame")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)
