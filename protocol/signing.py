"""MAVLink 2 message signing configuration.

Theory of operation
-------------------
MAVLink 2 signing (devguide ``guide/message_signing.md``) appends a 13-byte trailer: ``link_id`` (u8),
a 48-bit timestamp in 10 µs units since 2015-01-01T00:00:00Z (Unix 1420070400 s), and the first 48 bits of
``SHA-256(secret_key + header + payload + CRC + link_id + timestamp)``.  The receiver rejects a frame
whose timestamp is not newer than the last one of its ``(link_id, sysid, compid)`` stream, whose
signature does not match, or (for a new stream) that is more than one minute behind its own clock.

We do not re-implement any of this: :func:`apply_signing` configures the ``signing`` state of a pymavlink
``MAVLink`` object exactly like ``mavutil.mavfile.setup_signing`` does (we do not import ``mavutil``
because importing it has side effects).  pymavlink then signs outgoing frames and verifies incoming
ones, and keeps the counters ``sig_count``, ``goodsig_count``, ``badsig_count``, ``unsigned_count``
(unsigned frames *accepted*) and ``reject_count`` (frames rejected).

Clock: pymavlink's signing clock is the wall clock.  :class:`SigningConfig` takes an explicit
``initial_timestamp`` (10 µs units) for deterministic tests; when it is ``None``, :func:`apply_signing`
reads the clock passed as ``wall_clock`` (seconds since the Unix epoch, default :func:`time.time`)
exactly once.  That is the only clock read in the sans-I/O core and it is injectable.

The key is never logged: :class:`SigningConfig`'s ``repr`` hides it.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .errors import InvalidArgumentError

__all__ = [
    "SigningConfig",
    "apply_signing",
    "signing_timestamp",
    "resign_frame",
    "SIGNING_EPOCH_UNIX_S",
]

log = logging.getLogger(__name__)

#: Unix time (s) of the MAVLink signing epoch, 2015-01-01T00:00:00Z.
SIGNING_EPOCH_UNIX_S = 1420070400


def signing_timestamp(unix_time_s: float) -> int:
    """Convert a Unix time to a MAVLink signing timestamp.

    Args:
        unix_time_s: seconds since the Unix epoch.

    Returns:
        Timestamp in 10 µs units since 2015-01-01 (clamped at 0 before the epoch).
    """
    return int(max(unix_time_s - SIGNING_EPOCH_UNIX_S, 0.0) * 100_000)


@dataclass(frozen=True)
class SigningConfig:
    """MAVLink 2 signing parameters for one link.

    Attributes:
        secret_key: 32-byte shared secret (hidden from ``repr``).
        link_id: link id put into outgoing signatures, 0..255.
        sign_outgoing: sign frames we send.
        allow_unsigned: accept unsigned frames on receive (they are still counted).
        allow_unsigned_msgids: ids accepted unsigned even when ``allow_unsigned`` is False
            (e.g. RADIO_STATUS = 109, as MAVProxy and ArduPilot do).
        initial_timestamp: starting signing timestamp in 10 µs units since 2015-01-01, or ``None`` to take
            it from the wall clock when the config is applied.
    """

    secret_key: bytes = field(repr=False)
    link_id: int = 0
    sign_outgoing: bool = True
    allow_unsigned: bool = False
    allow_unsigned_msgids: frozenset[int] = frozenset()
    initial_timestamp: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.secret_key, bytes | bytearray) or len(self.secret_key) != 32:
            raise InvalidArgumentError(
                f"secret_key must be 32 bytes, got {type(self.secret_key).__name__} "
                f"of length {len(self.secret_key) if hasattr(self.secret_key, '__len__') else '?'}"
            )
        if not 0 <= self.link_id <= 255:
            raise InvalidArgumentError(f"link_id must be 0..255, got {self.link_id}")
        if self.initial_timestamp is not None and not 0 <= self.initial_timestamp < 1 << 48:
            raise InvalidArgumentError(f"initial_timestamp must be 0..2**48-1, got {self.initial_timestamp}")
        object.__setattr__(self, "secret_key", bytes(self.secret_key))
        object.__setattr__(self, "allow_unsigned_msgids", frozenset(self.allow_unsigned_msgids))

    @classmethod
    def from_passphrase(cls, passphrase: str, **kwargs: Any) -> SigningConfig:
        """Build a config whose key is SHA-256(passphrase), as MAVProxy's ``signing setup`` does.

        Args:
            passphrase: the passphrase (UTF-8 encoded before hashing).
            **kwargs: other :class:`SigningConfig` fields.

        Returns:
            The config.

        Raises:
            InvalidArgumentError: if the passphrase is empty or another field is invalid.
        """
        if not passphrase:
            raise InvalidArgumentError("passphrase must not be empty")
        return cls(secret_key=hashlib.sha256(passphrase.encode("utf-8")).digest(), **kwargs)

    @classmethod
    def from_hex(cls, hex_key: str, **kwargs: Any) -> SigningConfig:
        """Build a config from a 64-hex-digit key.

        Args:
            hex_key: 64 hexadecimal digits (whitespace ignored).
            **kwargs: other :class:`SigningConfig` fields.

        Returns:
            The config.

        Raises:
            InvalidArgumentError: if the text is not 32 bytes of hex (the key is not echoed).
        """
        text = "".join(hex_key.split())
        try:
            key = bytes.fromhex(text)
        except ValueError:
            raise InvalidArgumentError(f"key is not valid hex ({len(text)} characters)") from None
        return cls(secret_key=key, **kwargs)

    def accepts_unsigned(self, msgid: int) -> bool:
        """Return True if an unsigned frame with ``msgid`` is acceptable under this config."""
        return self.allow_unsigned or msgid in self.allow_unsigned_msgids


def apply_signing(
    mav: Any, config: SigningConfig | None, wall_clock: Callable[[], float] = time.time
) -> None:
    """Configure (or disable) signing on a pymavlink ``MAVLink`` object.

    Mirrors ``mavutil.mavfile.setup_signing`` / ``disable_signing``.  An ``allow_unsigned_callback``
    is always installed so that pymavlink counts every rejected unsigned frame in ``reject_count``.

    Args:
        mav: a ``pymavlink.dialects.v20.common.MAVLink`` instance.
        config: the signing config, or ``None`` to disable signing.
        wall_clock: Unix-time clock read once when ``config.initial_timestamp`` is ``None`` (s).
    """
    s = mav.signing
    if config is None:
        s.secret_key = None
        s.sign_outgoing = False
        s.allow_unsigned_callback = None
        s.link_id = 0
        s.timestamp = 0
        return
    s.secret_key = config.secret_key
    s.sign_outgoing = config.sign_outgoing
    s.link_id = config.link_id

    def _allow_unsigned(_mav: Any, msgid: int) -> bool:
        return config.accepts_unsigned(msgid)

    s.allow_unsigned_callback = _allow_unsigned
    ts = config.initial_timestamp
    if ts is None:
        ts = signing_timestamp(wall_clock())
    s.timestamp = ts
    log.debug("signing enabled: link_id=%d sign_outgoing=%s", config.link_id, config.sign_outgoing)


def resign_frame(frame: bytearray | memoryview, secret_key: bytes) -> None:
    """Recompute, in place, the signature of a signed MAVLink 2 frame whose header or CRC was changed
    (e.g. a new sequence number, :func:`protocol.batch.restamp_frames`); link id and timestamp are kept.

    The signature is the first 6 bytes of SHA-256(secret_key + frame without its last 6 bytes), as
    pymavlink's ``MAVLink_message.sign_packet`` computes it.

    Args:
        frame: one whole signed frame (header, payload, CRC, link id, timestamp, signature).
        secret_key: the 32-byte key it was signed with.

    Raises:
        InvalidArgumentError: the frame is not a signed MAVLink 2 frame.
    """
    if len(frame) < 25 or frame[0] != 0xFD or not frame[2] & 0x01 or len(frame) != 12 + frame[1] + 13:
        raise InvalidArgumentError(f"not a whole signed MAVLink 2 frame ({len(frame)} bytes)")
    h = hashlib.sha256()
    h.update(secret_key)
    h.update(frame[:-6])
    frame[-6:] = h.digest()[:6]
