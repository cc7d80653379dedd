"""Messages to CDR bytes and back: rosbags' generated code, and flatcdr's faster code for the flat loanable
types (Image, CompressedImage, OpticalFlow, ...), which gives the same messages and bytes.

CDR here is little endian with the 4-byte encapsulation header, as a ROS 2 node sends it; every failure is
an InterfaceError.
"""

from __future__ import annotations

import ctypes
import struct
from struct import pack_into
from typing import Any

from physpose.interfaces.flatcdr import flat_decoder, flat_serializer
from physpose.interfaces.typestore import InterfaceError, decode_cdr, type_name_of, typestore

__all__ = ["deserialize", "serialize", "serialize_into", "serialized_size"]

_new_bytes = ctypes.pythonapi.PyBytes_FromStringAndSize
_new_bytes.restype = ctypes.py_object
_new_bytes.argtypes = [ctypes.c_void_p, ctypes.c_ssize_t]
_bytes_address = ctypes.pythonapi.PyBytes_AsString
_bytes_address.restype = ctypes.c_void_p
_bytes_address.argtypes = [ctypes.py_object]


def serialize(msg: object, msg_type: str | None = None) -> bytes:
    """CDR bytes (little endian, with the encapsulation header) of a message."""
    name = msg_type or type_name_of(msg)
    fast = flat_serializer(name)
    if fast is not None and (data := fast(msg)) is not None:  # a flat loanable type, its array a numpy array
        return data
    store = typestore()
    try:
        msgdef = store.get_msgdef(name)
        size = 4 + msgdef.getsize_cdr(0, msg, store)
        out: bytes = _new_bytes(None, size)
        address = _bytes_address(out)
        ctypes.memset(address, 0, size)  # alignment padding must be zeros: identical inputs, identical bytes
        view = memoryview((ctypes.c_char * size).from_address(address)).cast("B")
        pack_into("BB", view, 0, 0, 1)
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
        view.release()
    except Exception as err:  # rosbags raises several types for a malformed object
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err
    if end + 4 != size:
        raise InterfaceError(f"serializing {name} wrote {end + 4} of {size} bytes")
    return out


def serialized_size(msg: object, msg_type: str | None = None) -> int:
    """Bytes of `msg`'s CDR with the encapsulation header."""
    name = msg_type or type_name_of(msg)
    store = typestore()
    try:
        return 4 + int(store.get_msgdef(name).getsize_cdr(0, msg, store))
    except Exception as err:
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err


def serialize_into(out: Any, msg: object, msg_type: str | None = None) -> int:
    """Writes `msg`'s CDR (with the encapsulation header) at the start of `out`, a writable uint8 numpy array of
    at least serialized_size bytes (a loan in shared memory); returns the bytes written. The first 64 KiB are
    zeroed first, so the padding of small messages is zeros as `serialize` makes it; past that, the padding
    between the fields of a big message keeps whatever the buffer held (receivers never read it)."""
    name = msg_type or type_name_of(msg)
    store = typestore()
    try:
        msgdef = store.get_msgdef(name)
        size = 4 + msgdef.getsize_cdr(0, msg, store)
        if len(out) < size:
            raise ValueError(f"needs {size} bytes, the buffer has {len(out)}")
        ctypes.memset(out.ctypes.data, 0, min(size, 1 << 16))
        view = memoryview(out)[:size]
        pack_into("BB", view, 0, 0, 1)
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
        view.release()
    except Exception as err:
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err
    if end + 4 != size:
        raise InterfaceError(f"serializing {name} wrote {end + 4} of {size} bytes")
    return int(size)


def deserialize(data: bytes | bytearray | memoryview, msg_type: str) -> Any:
    """A message from CDR bytes; raises InterfaceError on malformed data, never anything else."""
    view = memoryview(data)
    decoder = flat_decoder(msg_type)
    if decoder is not None and len(view) >= 4 and view[0] == 0 and view[1] == 1:  # little-endian CDR
        try:
            return decoder(view)
        except (struct.error, ValueError, UnicodeDecodeError, IndexError) as err:
            raise InterfaceError(f"malformed {msg_type} ({len(data)} bytes): {err}") from err
    try:
        # a memoryview makes rosbags return numpy views onto `data` instead of copies
        return decode_cdr(typestore(), view, msg_type)
    except Exception as err:  # truncated or garbage bytes surface as struct/index/value errors
        raise InterfaceError(f"malformed {msg_type} ({len(data)} bytes): {err}") from err
