"""The link to a rig: the wire protocol (messages, COBS, CRC-16), serial/pty/UDP links, the
host loop and its watchdog, the rig side and the virtual rig (docs/reference/protocol.md)."""
