"""AD4-B binary protocol: golden byte vectors, whole / split / byte by byte, junk counted."""
import pytest

from torsion.rig import ad4
from torsion.rig.errors import ProtocolError
from torsion.rig.frames import StreamDecoder

# (request name, kwargs, request bytes, device-side decoded request)
REQUESTS = [
    ("ping", {}, b"\x41", ad4.Ad4Request("ping")),
    ("read_position", {}, b"\x01", ad4.Ad4Request("read_position")),
    ("read_status", {}, b"\x55", ad4.Ad4Request("read_status")),
    ("init_counter", {"mode": 4, "preset": 0x123456}, b"\x22\x04\x56\x34\x12\x00",
     ad4.Ad4Request("init_counter", mode=4, preset=0x123456)),
    ("init_counter", {"mode": 1, "preset": 0}, b"\x22\x01\x00\x00\x00\x00",
     ad4.Ad4Request("init_counter", mode=1, preset=0)),
]

# (expected command, reply bytes, decoded fields)
REPLIES = [
    ("ping", b"\x34", {}),
    ("read_position", b"\x56\x34\x12\x00", {"count": 0x123456}),
    ("read_position", b"\xff\xff\xff\x00", {"count": 0xFFFFFF}),
    ("read_status", b"\x19", {"status": 0x19}),
    ("init_counter", b"\x7c", {}),
]


def chunkings(data: bytes):
    yield [data]
    for cut in range(1, len(data)):
        yield [data[:cut], data[cut:]]
    yield [data[i:i + 1] for i in range(len(data))]


@pytest.mark.parametrize("name,kw,raw,decoded", REQUESTS)
def test_request_golden_vectors_every_chunking(name, kw, raw, decoded):
    assert ad4.encode_request(name, **kw) == raw
    for chunks in chunkings(raw + raw):  # back to back
        dec = StreamDecoder(ad4.decode_request)
        frames = [f for c in chunks for f in dec.feed(c)]
        assert frames == [decoded, decoded]
        assert dec.counters.garbage_bytes == 0 and not dec.buffer


@pytest.mark.parametrize("name,kw,raw,decoded", REQUESTS)
def test_request_garbage_prefix_skipped_and_counted(name, kw, raw, decoded):
    garbage = b"\x00\xff\x13\x7e"
    for chunks in chunkings(garbage + raw):
        dec = StreamDecoder(ad4.decode_request)
        frames = [f for c in chunks for f in dec.feed(c)]
        assert frames == [decoded]
        assert dec.counters.garbage_bytes == len(garbage)


def test_init_with_unknown_mode_is_a_counted_bad_frame():
    dec = StreamDecoder(ad4.decode_request)
    assert dec.feed(b"\x22\x07\x00\x00\x00\x00\x01") == [ad4.Ad4Request("read_position")]
    assert dec.counters.bad_frames == 1


@pytest.mark.parametrize("expect,raw,fields", REPLIES)
def test_reply_golden_vectors_every_chunking(expect, raw, fields):
    for chunks in chunkings(raw):
        buf, frames = b"", []
        for c in chunks:
            buf += c
            used, frame = ad4.decode_reply(buf, expect)
            if frame is not None:
                frames.append(frame)
            buf = buf[used:]
        assert len(frames) == 1 and frames[0].command == expect and frames[0].raw == raw
        for k, v in fields.items():
            assert getattr(frames[0], k) == v
        assert buf == b""


def test_ping_reply_after_garbage_is_found_and_garbage_counted():
    dec = StreamDecoder(lambda b: ad4.decode_reply(b, "ping"))
    assert [f.command for f in dec.feed(b"\x00\x99\x12")] == []
    assert [f.command for f in dec.feed(b"\x34")] == ["ping"]
    assert dec.counters.garbage_bytes == 3


def test_position_reply_encoding_wraps_at_24_bits():
    assert ad4.encode_position_reply(0x1000001) == b"\x01\x00\x00\x00"
    assert ad4.encode_position_reply(-1) == b"\xff\xff\xff\x00"
    assert ad4.encode_position_reply(-1, byte3="sign_extend") == b"\xff\xff\xff\xff"


def test_sign_extend_byte3_checked_by_host():
    good = ad4.encode_position_reply(0x800001, byte3="sign_extend")
    assert ad4.decode_reply(good, "read_position", byte3="sign_extend")[1].count == 0x800001
    bad = good[:3] + b"\x00"
    used, junk = ad4.decode_reply(bad, "read_position", byte3="sign_extend")
    assert used == 4 and junk.reason == "bad_frame"


def test_device_reply_encoders():
    assert ad4.encode_ping_reply() == b"4"
    assert ad4.encode_status_reply(0x10) == b"\x10"
    assert ad4.encode_init_reply(b"\x22\x04\x00\x00\x00\x00") == b"\x26"


@pytest.mark.parametrize("call,match", [
    (lambda: ad4.encode_init_counter(mode=4, preset=1 << 24), "24-bit"),
    (lambda: ad4.encode_init_counter(mode=300), "byte"),
    (lambda: ad4.encode_request("jump"), "unknown AD4 command"),
    (lambda: ad4.decode_reply(b"", "jump"), "unknown AD4 command"),
    (lambda: ad4.decode_reply(b"", "ping", byte3="maybe"), "byte3"),
])
def test_bad_arguments_raise(call, match):
    with pytest.raises(ProtocolError, match=match):
        call()
