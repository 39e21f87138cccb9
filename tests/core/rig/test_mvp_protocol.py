"""MVP 2001 ASCII protocol: golden vectors for every command, every chunking, junk counted."""
import pytest

from torsion.rig import mvp
from torsion.rig.errors import ProtocolError
from torsion.rig.frames import StreamDecoder


def chunkings(data: bytes):
    yield [data]
    for cut in range(1, len(data)):
        yield [data[:cut], data[cut:]]
    yield [data[i:i + 1] for i in range(len(data))]


def feed_all(dec, chunks):
    return [f for c in chunks for f in dec.feed(c)]


# Golden request for every command: query (or action) form, and the set form for parameters.
GOLDEN_REQUESTS = []
for name, spec in mvp.COMMANDS.items():
    GOLDEN_REQUESTS.append((4, name, None, f"4 {name}\r".encode()))
    if spec.kind == "parameter":
        GOLDEN_REQUESTS.append((4, name, -100, f"4 {name} -100\r".encode()))
GOLDEN_REQUESTS.append((1, "W", 2047, b"1 W 2047\r"))


@pytest.mark.parametrize("node,cmd,arg,raw", GOLDEN_REQUESTS, ids=lambda v: repr(v))
def test_request_golden_vectors_every_chunking(node, cmd, arg, raw):
    assert mvp.encode_request(node, cmd, arg) == raw
    want = mvp.MvpRequest(node, cmd, arg)
    for chunks in chunkings(raw + raw):
        dec = StreamDecoder(mvp.decode_request)
        assert feed_all(dec, chunks) == [want, want]
        assert dec.counters == type(dec.counters)()


def test_request_is_case_insensitive_and_lf_tolerant():
    dec = StreamDecoder(mvp.decode_request)
    assert dec.feed(b"4 en\r\n12 sp 300\r") == [mvp.MvpRequest(4, "EN"), mvp.MvpRequest(12, "SP", 300)]


def test_request_checksum_golden_and_bad():
    # "4 AC 100": sum = 0x34+0x20+0x41+0x43+0x20+0x31+0x30+0x30 = 393 = 0x189 -> 0x89 -> '8' '9'
    raw = mvp.encode_request(4, "AC", 100, checksum_mode=True)
    assert raw == b"4 AC 100#89\r"
    for chunks in chunkings(raw):
        dec = StreamDecoder(lambda b: mvp.decode_request(b, checksum_mode=True))
        assert feed_all(dec, chunks) == [mvp.MvpRequest(4, "AC", 100)]
    dec = StreamDecoder(lambda b: mvp.decode_request(b, checksum_mode=True))
    assert dec.feed(b"4 AC 100#88\r4 AC 100\r" + raw) == [mvp.MvpRequest(4, "AC", 100)]
    assert dec.counters.bad_checksums == 2   # wrong one, and a missing one in checksum mode


def test_request_garbage_prefix_and_garbage_lines_counted():
    dec = StreamDecoder(mvp.decode_request)
    frames = dec.feed(b"\x00\xffzz4 EN\rhello\r4 DI\r")
    assert frames == [mvp.MvpRequest(4, "EN"), mvp.MvpRequest(4, "DI")]
    assert dec.counters.garbage_bytes == len(b"\x00\xffzz") + len(b"hello")


# Golden replies: (bytes, kind, node, raw value, width, signed)
GOLDEN_REPLIES = [
    (b"\r\n0004 0064\r\n", "value", 4, 0x64, 4, 100),            # docs/rig-protocols.md example: 4 AC -> 100
    (b"\r\n0001 FF9C\r\n", "value", 1, 0xFF9C, 4, -100),          # 4-digit two's complement
    (b"\r\n0001 FFFFFC18\r\n", "value", 1, 0xFFFFFC18, 8, -1000),  # 8 digits (POS/LA/LR/EP/LL)
    (b"\r\n0003 00012345\r\n", "value", 3, 0x12345, 8, 0x12345),
    (b"\r\nOK\r\n", "ok", None, None, None, None),
    (b"\r\nMVP2001 Ready\r\n", "banner", None, None, None, None),
]


@pytest.mark.parametrize("raw,kind,node,value,width,signed", GOLDEN_REPLIES)
def test_reply_golden_vectors_every_chunking(raw, kind, node, value, width, signed):
    for chunks in chunkings(raw + raw):
        dec = StreamDecoder(mvp.decode_reply)
        frames = feed_all(dec, chunks)
        want = [(kind, node, value, width, signed)] * 2
        assert [(f.kind, f.node, f.value, f.width, f.signed) for f in frames] == want
        assert dec.counters == type(dec.counters)()


@pytest.mark.parametrize("node,value,width,raw", [
    (4, 100, 4, b"\r\n0004 0064\r\n"), (1, -100, 4, b"\r\n0001 FF9C\r\n"), (1, -1000, 8, b"\r\n0001 FFFFFC18\r\n")])
def test_reply_encoder_matches_golden(node, value, width, raw):
    assert mvp.encode_value_reply(node, value, width) == raw


def test_reply_checksum_mode_golden_bad_and_missing():
    raw = mvp.encode_value_reply(4, 100, 4, checksum_mode=True)
    # "0004 0064": sum = 3*0x30+0x34 + 0x20 + 2*0x30+0x36+0x34 = 430 = 0x1AE -> 0xAE -> ':' '>'
    assert raw == b"\r\n0004 0064#:>\r\n"
    for chunks in chunkings(raw):
        dec = StreamDecoder(lambda b: mvp.decode_reply(b, checksum_mode=True))
        assert [f.value for f in feed_all(dec, chunks)] == [100]
    dec = StreamDecoder(lambda b: mvp.decode_reply(b, checksum_mode=True))
    frames = dec.feed(b"\r\n0004 0064#:?\r\n" + b"\r\n0004 0064\r\n" + raw + mvp.encode_ok(checksum_mode=True))
    assert [f.kind for f in frames] == ["value", "ok"]
    assert dec.counters.bad_checksums == 2


def test_reply_garbage_prefix_and_lines_counted():
    dec = StreamDecoder(mvp.decode_reply)
    frames = dec.feed(b"\x00\x01junk\r\n0004 0064\r\n\r\nxx0002 0001\r\n")
    assert [(f.node, f.value) for f in frames] == [(4, 100), (2, 1)]
    assert dec.counters.garbage_bytes == len(b"\x00\x01junk") + len(b"xx")


def test_endless_line_is_dropped_as_garbage():
    dec = StreamDecoder(mvp.decode_reply)
    assert dec.feed(b"x" * 100) == []
    assert dec.counters.garbage_bytes == 100 and not dec.buffer


@pytest.mark.parametrize("duty,word", [(0.0, 0), (1.0, 2047), (0.5, 1024), (-1.0, 2048), (-0.5, 3071), (-1e-6, 0)])
def test_duty_word_mapping(duty, word):
    assert mvp.duty_to_word(duty) == word
    assert mvp.word_to_duty(word) == pytest.approx(duty, abs=0.5 / 2047)


@pytest.mark.parametrize("call,match", [
    (lambda: mvp.encode_request(4, "JUMP"), "unknown MVP command"),
    (lambda: mvp.encode_request(64, "EN"), "node must be 0..63"),
    (lambda: mvp.encode_request(4, "POS", 3), "read-only"),
    (lambda: mvp.encode_value_reply(4, 1 << 16, 4), "does not fit"),
    (lambda: mvp.duty_to_word(1.5), "within -1..\\+1"),
    (lambda: mvp.word_to_duty(5000), "0..4095"),
])
def test_bad_arguments_raise(call, match):
    with pytest.raises(ProtocolError, match=match):
        call()
