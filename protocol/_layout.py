"""Wire layouts of MAVLink 2 messages derived from pymavlink's generated class metadata.

Theory of operation
-------------------
pymavlink's generated message classes carry everything needed to lay out a payload without
hand-written tables:

* ``ordered_fieldnames`` -- fields in *wire* order (size-sorted by mavgen, extensions last);
* ``native_format``      -- one struct code per wire field (``c`` for char arrays);
* ``array_lengths``      -- per wire field, 0 for scalars, N for ``type[N]`` arrays;
* ``crc_extra`` / ``id`` -- the CRC_EXTRA seed byte and the 24-bit message id;
* ``unpacker``           -- a precompiled ``struct.Struct`` for the full (untruncated) payload.

:func:`build_layout` turns one class into a :class:`MessageLayout` with a packed little-endian numpy
structured dtype (used by the batch encoder/decoder) and the per-field defaults of pymavlink's
``<name>_encode`` method (extension fields and HEARTBEAT ``mavlink_version=3``).

Nothing is cached at module level: callers (Encoder/Decoder objects) keep their own layouts.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as _mav

from .errors import InvalidArgumentError

__all__ = ["MessageLayout", "build_layout", "message_class", "x25_table"]

_NUMPY_CODES: dict[str, str] = {
    "B": "u1",
    "b": "i1",
    "H": "<u2",
    "h": "<i2",
    "I": "<u4",
    "i": "<i4",
    "Q": "<u8",
    "q": "<i8",
    "f": "<f4",
    "d": "<f8",
}


@dataclass(frozen=True)
class MessageLayout:
    """Payload layout of one MAVLink message type.

    Attributes:
        msgcls: the pymavlink message class.
        msgid: 24-bit message id.
        name: message name, e.g. ``"ATTITUDE"``.
        crc_extra: CRC_EXTRA byte mixed into the frame CRC.
        fieldnames: fields in pymavlink's (XML) order, as used by ``to_dict``.
        wire_fields: fields in wire order.
        wire_codes: struct code per wire field (``"c"`` = char).
        array_lengths: per wire field, 0 for scalars or the array length.
        payload_len: full payload length in bytes before MAVLink 2 trailing-zero truncation.
        unpacker: pymavlink's struct for the full payload.
        dtype: packed little-endian numpy structured dtype of the full payload.
        defaults: default value per field name taken from pymavlink's ``<name>_encode`` signature.
        has_arrays: True if any wire field is an array.
    """

    msgcls: type
    msgid: int
    name: str
    crc_extra: int
    fieldnames: tuple[str, ...]
    wire_fields: tuple[str, ...]
    wire_codes: tuple[str, ...]
    array_lengths: tuple[int, ...]
    payload_len: int
    unpacker: struct.Struct
    dtype: np.dtype
    defaults: dict[str, Any] = field(default_factory=dict)
    has_arrays: bool = False


def message_class(msg: str | int | type) -> type:
    """Resolve a message name, id or class to the pymavlink message class.

    Args:
        msg: ``"GLOBAL_POSITION_INT"``, ``33`` or ``MAVLink_global_position_int_message``.

    Returns:
        The pymavlink message class: the common dialect's, else ardupilotmega's (ArduPilot's own messages such
        as AHRS or SIMSTATE).

    Raises:
        InvalidArgumentError: if the message is in neither dialect.
    """
    from pymavlink.dialects.v20 import ardupilotmega as _fwd  # (precompiled by pip: cheap to import)

    if isinstance(msg, type):
        if not (issubclass(msg, _mav.MAVLink_message) or issubclass(msg, _fwd.MAVLink_message)):
            raise InvalidArgumentError(f"{msg!r} is not a pymavlink message class")
        return msg
    if isinstance(msg, int):
        cls = _mav.mavlink_map.get(msg) or _fwd.mavlink_map.get(msg)
        if cls is None:
            raise InvalidArgumentError(f"msgid {msg} is not in the common or ardupilotmega dialect")
        return cls
    attr = "MAVLink_" + msg.lower() + "_message"
    cls = getattr(_mav, attr, None) or getattr(_fwd, attr, None)
    if cls is None:
        raise InvalidArgumentError(f"message {msg!r} is not in the common or ardupilotmega dialect")
    return cls
    attr = "MAVLink_" + msg.lower() + "_message"
    cls = getattr(_mav, attr, None)
    if cls is None:
        raise InvalidArgumentError(f"message {msg!r} is not in the common dialect")
    return cls


def _encode_defaults(name: str) -> dict[str, Any]:
    fn = getattr(_mav.MAVLink, name.lower() + "_encode", None)
    if fn is None:
        return {}
    # the parameters with a default, as inspect.signature lists them, read off the code object (inspect.signature
    # cost 0.1 ms a call: 0.3 s of the simulator's start, which builds 12 layouts for each of its 360 parsers)
    code = fn.__code__
    names = code.co_varnames[:code.co_argcount]
    defaults = fn.__defaults__ or ()
    out: dict[str, Any] = dict(zip(names[len(names) - len(defaults):], defaults, strict=True))
    out.update(fn.__kwdefaults__ or {})
    out.pop("self", None)
    return out


def build_layout(msg: str | int | type) -> MessageLayout:
    """Derive the :class:`MessageLayout` of one message from pymavlink's metadata.

    Args:
        msg: message name, id or pymavlink class.

    Returns:
        The layout.

    Raises:
        InvalidArgumentError: if the message is unknown or uses an unsupported type code.
    """
    cls: Any = message_class(msg)
    codes = tuple(chr(c) for c in bytes(cls.native_format)[1:])
    wire = tuple(cls.ordered_fieldnames)
    alens = tuple(int(a) for a in cls.array_lengths)
    if not (len(codes) == len(wire) == len(alens)):
        raise InvalidArgumentError(f"{cls.msgname}: inconsistent pymavlink metadata")
    dt_fields: list[tuple[Any, ...]] = []
    for fname, code, alen in zip(wire, codes, alens, strict=True):
        if code == "c":
            dt_fields.append((fname, f"S{max(alen, 1)}"))
        elif code in _NUMPY_CODES:
            if alen:
                dt_fields.append((fname, _NUMPY_CODES[code], (alen,)))
            else:
                dt_fields.append((fname, _NUMPY_CODES[code]))
        else:
            raise InvalidArgumentError(f"{cls.msgname}.{fname}: unsupported struct code {code!r}")
    dtype = np.dtype(dt_fields)
    if dtype.itemsize != cls.unpacker.size:
        raise InvalidArgumentError(
            f"{cls.msgname}: numpy layout {dtype.itemsize} B != pymavlink {cls.unpacker.size} B"
        )
    return MessageLayout(
        msgcls=cls,
        msgid=int(cls.id),
        name=str(cls.msgname),
        crc_extra=int(cls.crc_extra),
        fieldnames=tuple(cls.fieldnames),
        wire_fields=wire,
        wire_codes=codes,
        array_lengths=alens,
        payload_len=int(cls.unpacker.size),
        unpacker=cls.unpacker,
        dtype=dtype,
        defaults=_encode_defaults(str(cls.msgname)),
        has_arrays=any(alens),
    )


def x25_table() -> np.ndarray:
    """Return the 256-entry table of the reflected CRC-16/MCRF4XX (poly 0x1021 reflected = 0x8408).

    Returns:
        ``uint16`` array of shape [256]; ``crc = (crc >> 8) ^ table[(crc ^ byte) & 0xFF]``.
    """
    table = np.zeros(256, dtype=np.uint16)
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
        table[i] = crc
    return table
