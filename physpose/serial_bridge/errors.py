"""The one exception of physpose.serial_bridge."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["SerialBridgeError"]


class SerialBridgeError(PhysposeError):
    """A frame or payload that cannot be encoded or decoded, or a serial port that cannot be used.

    reason: a short key for counting (cobs, crc, version, length, short, payload, ...).
    """

    def __init__(self, message: str, reason: str = "error") -> None:
        super().__init__(message)
        self.reason = reason
