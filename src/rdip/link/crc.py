"""CRC-16/CCITT-FALSE (polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR;
check value 0x29B1 for b"123456789"), the checksum of every frame. Mirrored in C by
rdip_link.c."""

from __future__ import annotations


def _table() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        c = byte << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) if c & 0x8000 else (c << 1)
        rows.append(c & 0xFFFF)
    return tuple(rows)


_TABLE = _table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """The CRC-16/CCITT-FALSE of `data` (an int in [0, 65535])."""
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ _TABLE[((crc >> 8) ^ b) & 0xFF]
    return crc
