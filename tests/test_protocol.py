"""The UDP protocol codec (docs/protocol.md): round trips, defensive parsing, Inbox drops, auth, replays."""

from __future__ import annotations

import random
import struct
import zlib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smores_cli.core.errors import InputError
from smores_cli.core.geometry import Face
from smores_cli.execution.link.protocol import (
    MAGIC,
    MAX_DATAGRAM,
    VERSION,
    Ack,
    BadDatagram,
    Connector,
    Datagram,
    Dof,
    Heartbeat,
    Inbox,
    Mocap,
    MsgType,
    PoseRecord,
    State,
    Wheel,
    decode,
    encode,
    mocap_datagrams,
    read_key,
)

KEY = b"0123456789abcdef-shared-secret"

ids = st.text(st.characters(codec="utf-8"), min_size=1, max_size=16)  # <= 64 bytes of UTF-8
seqs = st.integers(0, 2 ** 32 - 1)
keys = st.one_of(st.none(), st.binary(min_size=1, max_size=70))
f32s = st.floats(-1e30, 1e30, allow_nan=False)
f64s = st.floats(allow_nan=False, allow_infinity=False)
faces = st.sampled_from(list(Face))
face_sets = st.frozensets(faces)
poses = st.builds(PoseRecord, ids, f64s, f64s, f64s, f64s)
bodies = st.one_of(
    st.builds(Wheel, f32s, f32s),
    st.builds(Dof, st.integers(0, 3), f32s),
    st.builds(Connector, faces, st.booleans()),
    st.builds(Ack, seqs, st.sampled_from(list(MsgType)), st.booleans()),
    st.builds(State, st.tuples(f32s, f32s, f32s, f32s), face_sets, face_sets, f32s, seqs),
    st.builds(Heartbeat, f64s),
)


def f32(x: float) -> float:
    return float(np.float32(x))


def expected(body):
    """``body`` as it reads back: f32 fields rounded."""
    if isinstance(body, Wheel):
        return Wheel(f32(body.left), f32(body.right))
    if isinstance(body, Dof):
        return Dof(body.index, f32(body.position))
    if isinstance(body, State):
        return State(tuple(f32(v) for v in body.dofs), body.energised, body.connected, f32(body.battery),
                     body.last_seq)
    return body


def forge(kind=MsgType.WHEEL, payload=b"\0" * 8, module=b"m1", seq=1, *, magic=MAGIC, version=VERSION, flags=0,
          tag=b"", crc=None) -> bytes:
    """A datagram built field by field (wire format of docs/protocol.md), CRC made right unless given."""
    head = struct.pack("<2sBBBIB", magic, version, int(kind), flags, seq, len(module)) + module
    head += struct.pack("<H", len(payload)) + payload + tag
    return head + struct.pack("<I", zlib.crc32(head) if crc is None else crc)


SAMPLES = [Wheel(1.5, -2.25), Dof(2, 0.5), Connector(Face.RIGHT, True), Ack(7, MsgType.CONNECTOR, False),
           State((0.0, 1.0, -1.0, 3.0), {Face.TOP, Face.LEFT}, {Face.TOP}, 7.5, 41), Heartbeat(12.25),
           Mocap((PoseRecord("3", 0.1, 0.2, 0.3, 1.0), PoseRecord("H0", -1.0, 2.0, 3.0, 1.0)))]


def module_of(body) -> str:
    return "" if isinstance(body, Mocap) else "m1"


# -- round trips ---------------------------------------------------------------------------------------------------

@given(ids, seqs, bodies, keys)
def test_every_message_round_trips(module, seq, body, key):
    data = encode(module, seq, body, key)
    assert decode(data, key) == Datagram(module, seq, expected(body))
    assert decode(data) == Datagram(module, seq, expected(body))  # no key: a tag is skipped


@given(st.lists(poses, max_size=12), seqs, keys)
def test_mocap_round_trips(records, seq, key):
    assert decode(encode("", seq, Mocap(tuple(records)), key), key) == Datagram("", seq, Mocap(tuple(records)))


@given(f64s)
def test_heartbeat_may_have_no_module(t):
    assert decode(encode("", 1, Heartbeat(t))) == Datagram("", 1, Heartbeat(t))


def test_wire_layout_is_the_documented_one():
    data = encode("m1", 258, Wheel(1.0, -2.0))
    head = b"SM" + bytes([1, 1, 0]) + (258).to_bytes(4, "little") + bytes([2]) + b"m1" + (8).to_bytes(2, "little")
    body = head + struct.pack("<2f", 1.0, -2.0)
    assert data == body + zlib.crc32(body).to_bytes(4, "little")
    tagged = encode("m1", 258, Wheel(1.0, -2.0), KEY)
    assert tagged[4] == 1 and len(tagged) == len(data) + 32
    assert forge(MsgType.WHEEL, struct.pack("<2f", 1.0, -2.0), seq=258) == data


def test_state_faces_on_the_wire_by_quarter():
    data = encode("m1", 1, State((0, 0, 0, 0), {Face.LEFT}, {Face.TOP, Face.RIGHT}, 7.0, 0))
    payload = data[14:14 + 26]  # after the 10-byte header, "m1" and the payload length
    assert payload[16] == 0b0010 and payload[17] == 0b1001
    assert encode("m1", 1, Connector(Face.BOTTOM, True))[14:16] == bytes([2, 1])


# -- defensive parsing ---------------------------------------------------------------------------------------------

@given(st.binary(max_size=200), keys)
def test_arbitrary_bytes_raise_only_bad_datagram(data, key):
    for d in (data, MAGIC + bytes([VERSION]) + data):
        try:
            decode(d, key)
        except BadDatagram as e:
            assert e.reason in ("length", "magic", "version", "crc", "type", "module", "auth", "payload")


@given(st.sampled_from(SAMPLES), st.binary(min_size=1, max_size=60), st.integers(0, 80))
def test_corrupted_fields_with_a_valid_crc_raise_only_bad_datagram(body, junk, at):
    """Overwrite bytes after the magic and fix the CRC: the parser sees any header and payload."""
    good = bytearray(encode(module_of(body), 1, body)[:-4])
    at = 3 + at % (len(good) - 3)
    good[at:at + len(junk)] = junk
    data = bytes(good) + struct.pack("<I", zlib.crc32(bytes(good)))
    try:
        d = decode(data)
    except BadDatagram:
        return
    assert decode(encode(d.module, d.seq, d.body)) == d  # what is accepted is a well-formed message


@pytest.mark.parametrize("key", [None, KEY])
@pytest.mark.parametrize("body", SAMPLES, ids=lambda b: type(b).__name__)
def test_every_bit_flip_and_truncation_is_caught(body, key):
    data = encode(module_of(body), 5, body, key)
    assert decode(data, key).body == body
    for i in range(len(data) * 8):
        flipped = bytearray(data)
        flipped[i // 8] ^= 1 << i % 8
        with pytest.raises(BadDatagram) as e:
            decode(bytes(flipped), key)
        assert e.value.reason in ("crc", "length", "magic", "version")
    for n in range(len(data)):
        with pytest.raises(BadDatagram) as e:
            decode(data[:n], key)
        assert e.value.reason in ("crc", "length")
    with pytest.raises(BadDatagram, match="length"):
        decode(data + b"\0", key)


WHEEL = struct.pack("<2f", 1.0, 2.0)
CRAFTED = {
    "length": [b"", b"SM\x01", forge()[:-1], forge() + b"x", forge(flags=1)],
    "magic": [forge(magic=b"MS"), b"GET / HTTP/1.1\r\n\r\n"],
    "version": [forge(version=0), forge(version=2)],
    "crc": [forge(crc=0), forge(crc=zlib.crc32(forge()[:-4]) ^ 1)],
    "type": [forge(kind=0), forge(kind=8), forge(kind=255)],
    "module": [forge(module=b"\xff\xfe"), forge(module=b"x" * 65), forge(module=b""),
               forge(MsgType.MOCAP, b"\0\0", module=b"m1")],
    "payload": [forge(payload=WHEEL[:7]), forge(payload=WHEEL + b"\0"), forge(payload=struct.pack("<2f", 1, np.nan)),
                forge(payload=struct.pack("<2f", np.inf, 1)), forge(MsgType.DOF, struct.pack("<Bf", 4, 0.0)),
                forge(MsgType.DOF, struct.pack("<Bf", 0, -np.inf)), forge(MsgType.CONNECTOR, bytes([4, 1])),
                forge(MsgType.CONNECTOR, bytes([0, 2])), forge(MsgType.ACK, struct.pack("<IBB", 1, 9, 1)),
                forge(MsgType.STATE, struct.pack("<4fBBfI", 0, 0, 0, 0, 16, 0, 7, 0)),
                forge(MsgType.STATE, struct.pack("<4fBBfI", 0, np.nan, 0, 0, 0, 0, 7, 0)),
                forge(MsgType.HEARTBEAT, struct.pack("<d", np.nan)), forge(MsgType.HEARTBEAT, b"\0" * 4),
                forge(MsgType.MOCAP, b"\0", module=b""), forge(MsgType.MOCAP, b"\1\0", module=b""),
                forge(MsgType.MOCAP, b"\0\0\0", module=b""),
                forge(MsgType.MOCAP, b"\1\0\0" + b"\0" * 32, module=b""),
                forge(MsgType.MOCAP, b"\1\0\1\xff" + b"\0" * 32, module=b""),
                forge(MsgType.MOCAP, b"\1\0\1a" + struct.pack("<4d", 0, 0, np.nan, 0), module=b""),
                forge(MsgType.MOCAP, b"\1\0\1a" + b"\0" * 32 + b"\0", module=b"")],
}


@pytest.mark.parametrize("reason", sorted(CRAFTED))
def test_each_drop_reason_is_raised_and_counted(reason):
    inbox = Inbox()
    for data in CRAFTED[reason]:
        with pytest.raises(BadDatagram) as e:
            decode(data)
        assert e.value.reason == reason, data
        assert inbox.accept(data, sender=("10.0.0.9", 9)) is None
    assert inbox.dropped == {reason: len(CRAFTED[reason])} and inbox.accepted == 0


def test_inbox_drops_unknown_modules_and_auth_failures_and_replays():
    inbox = Inbox(modules={"m1"}, key=KEY)
    assert inbox.accept(encode("m2", 1, Wheel(0, 0), KEY)) is None
    assert inbox.accept(encode("m1", 1, Wheel(0, 0))) is None
    assert inbox.accept(encode("m1", 1, Wheel(0, 0), b"another key")) is None
    assert inbox.accept(encode("m1", 1, Wheel(0, 0), KEY)) is not None
    assert inbox.accept(encode("m1", 1, Wheel(0, 0), KEY)) is None
    assert inbox.accept(encode("", 1, Mocap(()), KEY)) is not None  # mocap is always allowed
    assert inbox.dropped == {"module": 1, "auth": 2, "replay": 1} and inbox.accepted == 2


# -- authentication ------------------------------------------------------------------------------------------------

def test_a_key_rejects_untagged_and_wrongly_keyed_datagrams():
    for body in SAMPLES:
        module = module_of(body)
        assert decode(encode(module, 1, body, KEY), KEY).body == body
        for data in (encode(module, 1, body), encode(module, 1, body, KEY[:-1])):
            with pytest.raises(BadDatagram, match="auth"):
                decode(data, KEY)
        assert decode(encode(module, 1, body, KEY)).body == body  # no key: the tag is not checked


def test_a_forged_tag_is_rejected():
    good = encode("m1", 1, Wheel(1, 1), KEY)
    body = good[:-36]
    forged = body + bytes(32)
    with pytest.raises(BadDatagram, match="auth"):
        decode(forged + struct.pack("<I", zlib.crc32(forged)), KEY)
    tampered = encode("m1", 1, Wheel(1, 2))[:-4]  # a different payload under the right length
    tampered = tampered[:4] + b"\1" + tampered[5:] + good[-36:-4]
    with pytest.raises(BadDatagram, match="auth"):
        decode(tampered + struct.pack("<I", zlib.crc32(tampered)), KEY)


# -- replays -------------------------------------------------------------------------------------------------------

def test_replayed_duplicated_and_older_datagrams_are_dropped():
    inbox = Inbox()
    got = [inbox.accept(encode(m, s, Wheel(0, s) if m else Heartbeat(s)), sender=m) for m, s in
           [("a", 1), ("a", 2), ("a", 2), ("a", 1), ("b", 1), ("a", 4), ("a", 3), ("", 1), ("", 1), ("a", 5)]]
    assert [g is not None for g in got] == [True, True, False, False, True, True, False, True, False, True]
    assert inbox.dropped == {"replay": 4} and inbox.accepted == 6
    assert inbox.last_seq("a") == 5 and inbox.last_seq("b") == 1 and inbox.senders["b"] == "b"
    assert inbox.accept(encode("b", 0, Wheel(0, 0))) is None  # seq 0 is never accepted
    inbox.forget("a")
    assert inbox.accept(encode("a", 1, Wheel(0, 0))) is not None  # a restarted sender, once forgotten


def test_a_silent_sender_is_forgotten_after_forget_after_seconds():
    inbox = Inbox(forget_after=2.0)
    assert inbox.accept(encode("a", 50, Wheel(0, 0)), now=10.0) is not None
    assert inbox.accept(encode("a", 1, Wheel(0, 0)), now=11.0) is None  # restarted, but too soon
    assert inbox.accept(encode("a", 51, Wheel(0, 0)), now=11.5) is not None
    assert inbox.accept(encode("a", 1, Wheel(0, 0)), now=13.0) is None
    assert inbox.accept(encode("a", 1, Wheel(0, 0)), now=13.6) is not None  # 2.1 s after the last accepted
    assert inbox.accept(encode("a", 1, Wheel(0, 0)), now=13.7) is None
    assert inbox.dropped == {"replay": 3}


def test_garbage_is_all_dropped_and_counted():
    rng = random.Random(7)
    inbox = Inbox(modules={"m1"})
    prefixes = [b"", MAGIC, MAGIC + bytes([VERSION]), forge()[:12]]
    for i in range(2000):
        junk = rng.randbytes(rng.randrange(0, 120))
        assert inbox.accept(prefixes[i % 4] + junk) is None
    assert inbox.accepted == 0 and sum(inbox.dropped.values()) == 2000
    assert set(inbox.dropped) <= {"length", "magic", "version", "crc"}


# -- mocap ---------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("key", [None, KEY])
def test_mocap_datagrams_split_and_keep_order(key):
    records = [PoseRecord(str(i) if i % 7 else "é" * 32, i * 0.01, -i * 0.02, i * 0.001, 1.5) for i in range(500)]
    datagrams = mocap_datagrams(records, 10, key)
    assert len(datagrams) > 1 and all(len(d) <= MAX_DATAGRAM for d in datagrams)
    inbox = Inbox(modules={"m1"}, key=key)
    decoded = [inbox.accept(d) for d in datagrams]
    assert [d.seq for d in decoded] == list(range(10, 10 + len(datagrams))) and {d.module for d in decoded} == {""}
    assert [r for d in decoded for r in d.body.poses] == records
    for d, following in zip(datagrams, decoded[1:]):  # packed full: the next record would not have fitted
        assert len(d) + 1 + len(following.body.poses[0].module.encode()) + 32 > MAX_DATAGRAM


def test_mocap_datagrams_of_nothing_is_one_empty_datagram():
    (data,) = mocap_datagrams([], 1)
    assert decode(data) == Datagram("", 1, Mocap(()))


# -- sending errors ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("module, seq, body", [
    ("m1", 1, Wheel(float("nan"), 0)), ("m1", 1, Wheel(1e39, 0)), ("m1", 1, Dof(4, 0)),
    ("m1", 1, State((0, 0, 0), (), (), 7, 0)), ("m1", 1, Heartbeat(float("inf"))), ("m1", -1, Wheel(0, 0)),
    ("m1", 2 ** 32, Wheel(0, 0)), ("x" * 65, 1, Wheel(0, 0)), ("", 1, Wheel(0, 0)), ("m1", 1, Mocap(())),
    ("", 1, Mocap((PoseRecord("", 0, 0, 0, 0),))), ("m1", 1, Ack(2 ** 32, MsgType.ACK, True)),
])
def test_encode_refuses_what_decode_would_drop(module, seq, body):
    with pytest.raises(ValueError):
        encode(module, seq, body)


def test_encode_refuses_non_messages():
    with pytest.raises(TypeError):
        encode("m1", 1, (1.0, 2.0))


# -- key file ------------------------------------------------------------------------------------------------------

def test_read_key(tmp_path):
    path = tmp_path / "key"
    path.write_bytes(b"  s3cret\xff\n")
    assert read_key(path) == b"s3cret\xff"
    path.write_bytes(b" \n\t")
    for p in (path, tmp_path / "missing", tmp_path):
        with pytest.raises(InputError) as e:
            read_key(p)
        assert e.value.file == str(p)
