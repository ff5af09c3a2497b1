"""MAVLink 2 signing: good signed accepted, unsigned/wrong key rejected and counted, off accepts all."""

from __future__ import annotations

import hashlib

import pytest
from protocol_helpers import heartbeat

from protocol.codec import Encoder, Parser
from protocol.errors import InvalidArgumentError, SignatureError, UnsignedRejectedError
from protocol.signing import SigningConfig, signing_timestamp

T0 = signing_timestamp(1_800_000_000.0)  # fixed "now" for deterministic tests


def cfg(passphrase: str = "swarm-secret", **kw: object) -> SigningConfig:
    return SigningConfig.from_passphrase(passphrase, initial_timestamp=T0, **kw)  # type: ignore[arg-type]


def test_config_construction_and_repr_hides_key() -> None:
    c = cfg(link_id=3)
    assert c.secret_key == hashlib.sha256(b"swarm-secret").digest()
    assert c.link_id == 3 and c.sign_outgoing and not c.allow_unsigned
    assert c.secret_key.hex() not in repr(c) and "secret_key" not in repr(c)
    assert SigningConfig.from_hex(c.secret_key.hex()).secret_key == c.secret_key
    with pytest.raises(InvalidArgumentError):
        SigningConfig(secret_key=b"short")
    with pytest.raises(InvalidArgumentError) as ei:
        SigningConfig.from_hex("zz" * 32)
    assert "zz" not in str(ei.value)
    with pytest.raises(InvalidArgumentError):
        SigningConfig(secret_key=bytes(32), link_id=256)


def test_signed_frames_are_deterministic_and_accepted() -> None:
    a = Encoder(1, 1, cfg()).encode(heartbeat())
    b = Encoder(1, 1, cfg()).encode(heartbeat())
    assert a == b and len(a) == 21 + 13 and a[2] & 1
    p = Parser(cfg())
    out = p.feed(a)
    assert len(out) == 1 and out[0].get_signed()
    assert p.signing_counters()["goodsig_count"] == 1 and p.stats.ok == 1
    # Replay of the same frame (same timestamp) is rejected.
    assert p.feed(a) == [] and p.stats.bad_signature == 1


def test_unsigned_rejected_and_counted() -> None:
    p = Parser(cfg())
    out = p.feed(Encoder(1, 1).encode(heartbeat()))
    assert out == []
    assert p.stats.unsigned_rejected == 1
    assert isinstance(p.last_errors[0], UnsignedRejectedError)
    assert p.signing_counters()["reject_count"] == 1


def test_wrong_key_rejected_and_counted() -> None:
    p = Parser(cfg("right"))
    out = p.feed(Encoder(1, 1, cfg("wrong")).encode(heartbeat()))
    assert out == []
    assert p.stats.bad_signature == 1
    err = p.last_errors[0]
    assert isinstance(err, SignatureError) and not isinstance(err, UnsignedRejectedError)
    assert p.signing_counters()["badsig_count"] == 1


def test_allow_unsigned_and_signing_off() -> None:
    p = Parser(cfg(allow_unsigned=True))
    assert len(p.feed(Encoder(1, 1).encode(heartbeat()))) == 1
    assert p.signing_counters()["unsigned_count"] == 1
    p = Parser(cfg(allow_unsigned_msgids=frozenset({0})))
    assert len(p.feed(Encoder(1, 1).encode(heartbeat()))) == 1
    off = Parser()
    signed = Encoder(1, 1, cfg()).encode(heartbeat())
    unsigned = Encoder(1, 1).encode(heartbeat())
    assert len(off.feed(signed + unsigned)) == 2 and off.stats.errors == 0


def test_stale_new_stream_rejected() -> None:
    old = SigningConfig.from_passphrase("k", initial_timestamp=T0 - 10 * 60 * 100_000)  # 10 min behind
    p = Parser(SigningConfig.from_passphrase("k", initial_timestamp=T0))
    assert p.feed(Encoder(1, 1, old).encode(heartbeat())) == []
    assert p.stats.bad_signature == 1


def test_wall_clock_is_injectable() -> None:
    enc = Encoder(1, 1, SigningConfig.from_passphrase("k"), wall_clock=lambda: 1_800_000_000.0)
    assert enc.signing_timestamp == T0
