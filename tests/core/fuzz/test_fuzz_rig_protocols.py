"""Fuzzed AD4-B and MVP 2001 decoders: random bytes, truncated and bit-flipped frames.

What holds for every input (the decoders are pure ``decode(buffer) -> (used, frame)``, torsion.rig.frames):
nothing but the module's own frames comes out (no exception at all: a decoder returns Junk, it never raises on
bytes), ``0 <= used <= len(buffer)`` and ``used == 0`` only with "need more bytes", so a StreamDecoder always
terminates and buffers less than one frame. Resynchronisation, as stated in docs/faults.md:

- MVP 2001 (CR LF framed lines): every intact frame after any garbage or after a corrupted frame is decoded:
  the decoder is back in step at the next CR LF, at most MAX_LINE + 2 bytes later. In checksum mode a single
  flipped bit never gives a frame with another node or value.
- AD4-B device side (requests): after garbage, the decoder is back in step within 5 bytes of the valid stream
  (an init command byte 0x22 in the garbage swallows its 5 argument bytes) for the single-byte requests the
  host sends during a run. Host side: a reply has no framing; with ``byte3="sign_extend"`` a flip of the sign
  bit or of byte 3 is caught, other flips are not detectable (documented).
"""
from __future__ import annotations

from fuzzing import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from torsion.rig import ad4, mvp
from torsion.rig.frames import Junk, StreamDecoder

BYTES = st.binary(max_size=300)
CHUNKS = st.lists(st.integers(1, 40), min_size=1, max_size=30)


def _decode_all(decode, data: bytes, chunks: list[int]) -> tuple[list, StreamDecoder]:
    """Feed ``data`` in pieces of the given sizes (cycled); every feed must return (a hang fails the timeout)."""
    sd = StreamDecoder(decode)
    out, i, k = [], 0, 0
    while i < len(data):
        n = chunks[k % len(chunks)]
        out += sd.feed(data[i:i + n])
        i, k = i + n, k + 1
    return out, sd


def _check_contract(decode, buf: bytes, kinds: tuple[type, ...]) -> None:
    used, frame = decode(buf)
    assert 0 <= used <= len(buf)
    assert frame is None or isinstance(frame, (Junk, *kinds))
    if used == 0:
        assert frame is None, "a frame that consumes nothing would loop forever"
    if isinstance(frame, Junk):
        assert frame.raw and len(frame.raw) <= used


# --- AD4-B --------------------------------------------------------------------
@settings(max_examples=examples(300))
@given(buf=BYTES, expect=st.sampled_from(sorted(ad4.REPLY_LEN)), byte3=st.sampled_from(["ignore", "sign_extend"]))
def test_ad4_reply_decoder_contract(buf, expect, byte3):
    _check_contract(lambda b: ad4.decode_reply(b, expect, byte3=byte3), buf, (ad4.Ad4Reply,))


@settings(max_examples=examples(300))
@given(buf=BYTES)
def test_ad4_request_decoder_contract(buf):
    _check_contract(ad4.decode_request, buf, (ad4.Ad4Request,))


@settings(max_examples=examples(200))
@given(data=BYTES, chunks=CHUNKS, expect=st.sampled_from(sorted(ad4.REPLY_LEN)))
def test_ad4_stream_terminates_and_buffers_less_than_a_frame(data, chunks, expect):
    out, sd = _decode_all(lambda b: ad4.decode_reply(b, expect), data, chunks)
    assert len(sd.buffer) < ad4.REPLY_LEN[expect]
    out, sd = _decode_all(ad4.decode_request, data, chunks)
    assert len(sd.buffer) < max(ad4.REQUEST_LEN.values())


SINGLE_BYTE_REQUESTS = st.lists(st.sampled_from([ad4.encode_ping(), ad4.encode_read_position(),
                                                  ad4.encode_read_status()]), min_size=8, max_size=30)


@settings(max_examples=examples(300))
@given(garbage=BYTES, requests=SINGLE_BYTE_REQUESTS, chunks=CHUNKS)
def test_ad4_device_resynchronises_within_5_bytes_after_garbage(garbage, requests, chunks):
    out, _ = _decode_all(ad4.decode_request, garbage + b"".join(requests), chunks)
    want = [ad4.decode_request(r)[1] for r in requests]
    lost = next(j for j in range(len(want) + 1) if out[len(out) - len(want) + j:] == want[j:])
    assert lost <= 5, f"{lost} valid requests lost after {len(garbage)} garbage bytes"


@settings(max_examples=examples(300))
@given(count=st.integers(0, ad4.COUNTER_MODULUS - 1), bit=st.sampled_from([23, *range(24, 32)]))
def test_ad4_sign_extend_catches_a_flipped_sign_or_top_byte(count, bit):
    raw = bytearray(ad4.encode_position_reply(count, byte3="sign_extend"))
    raw[bit // 8] ^= 1 << (bit % 8)
    used, frame = ad4.decode_reply(bytes(raw), "read_position", byte3="sign_extend")
    assert used == 4 and isinstance(frame, Junk)


@settings(max_examples=examples(200))
@given(count=st.integers(0, ad4.COUNTER_MODULUS - 1), cut=st.integers(0, 3))
def test_ad4_truncated_reply_waits(count, cut):
    raw = ad4.encode_position_reply(count)[:cut]
    assert ad4.decode_reply(raw, "read_position") == (0, None)


# --- MVP 2001 -----------------------------------------------------------------
NODES = st.integers(0, 63)


@st.composite
def value_replies(draw, checksum_mode: bool) -> list[bytes]:
    n = draw(st.integers(1, 8))
    out = []
    for _ in range(n):
        width = draw(st.sampled_from([4, 8]))
        value = draw(st.integers(-(1 << (4 * width - 1)), (1 << (4 * width)) - 1))
        out.append(draw(st.sampled_from([
            mvp.encode_value_reply(draw(NODES), value, width, checksum_mode=checksum_mode),
            mvp.encode_ok(checksum_mode=checksum_mode)])))
    return out


@st.composite
def requests(draw, checksum_mode: bool) -> list[bytes]:
    out = []
    for _ in range(draw(st.integers(1, 8))):
        cmd = draw(st.sampled_from(sorted(mvp.COMMANDS)))
        arg = None if mvp.COMMANDS[cmd].kind == "query" else draw(st.none() | st.integers(-10**6, 10**6))
        out.append(mvp.encode_request(draw(NODES), cmd, arg, checksum_mode=checksum_mode))
    return out


@settings(max_examples=examples(300))
@given(buf=BYTES, checksum_mode=st.booleans())
def test_mvp_decoders_contract(buf, checksum_mode):
    _check_contract(lambda b: mvp.decode_reply(b, checksum_mode=checksum_mode), buf, (mvp.MvpReply,))
    _check_contract(lambda b: mvp.decode_request(b, checksum_mode=checksum_mode), buf, (mvp.MvpRequest,))


@settings(max_examples=examples(200))
@given(data=BYTES, chunks=CHUNKS)
def test_mvp_stream_terminates_and_buffers_at_most_a_line(data, chunks):
    for decode in (mvp.decode_reply, mvp.decode_request):
        _, sd = _decode_all(decode, data, chunks)
        assert len(sd.buffer) <= mvp.MAX_LINE + 2


def _frames(decode, data: bytes, chunks: list[int]) -> list:
    out, _ = _decode_all(decode, data, chunks)
    return [f for f in out if not isinstance(f, Junk)]


@settings(max_examples=examples(300))
@given(data=st.data(), garbage=BYTES, chunks=CHUNKS, checksum_mode=st.booleans())
def test_mvp_every_frame_after_garbage_is_decoded(data, garbage, chunks, checksum_mode):
    replies = data.draw(value_replies(checksum_mode))
    got = _frames(lambda b: mvp.decode_reply(b, checksum_mode=checksum_mode), garbage + b"".join(replies), chunks)
    want = [mvp.decode_reply(r, checksum_mode=checksum_mode)[1] for r in replies]
    assert [(f.kind, f.node, f.value) for f in got[len(got) - len(want):]] == \
        [(f.kind, f.node, f.value) for f in want]
    reqs = data.draw(requests(checksum_mode))
    # a request line ends at CR: garbage is cut from it by the CR the host sends before a request after a fault
    got_r = _frames(lambda b: mvp.decode_request(b, checksum_mode=checksum_mode),
                    garbage + b"\r" + b"".join(reqs), chunks)
    want_r = [mvp.decode_request(r, checksum_mode=checksum_mode)[1] for r in reqs]
    assert got_r[len(got_r) - len(want_r):] == want_r


@settings(max_examples=examples(400))
@given(data=st.data(), chunks=CHUNKS)
def test_mvp_a_flipped_bit_costs_at_most_its_frame_and_checksums_catch_it(data, chunks):
    replies = data.draw(value_replies(True))
    k = data.draw(st.integers(0, len(replies) - 1))
    bit = data.draw(st.integers(0, 8 * len(replies[k]) - 1))
    bad = bytearray(replies[k])
    bad[bit // 8] ^= 1 << (bit % 8)
    stream = b"".join(replies[:k]) + bytes(bad) + b"".join(replies[k + 1:])
    got = [(f.kind, f.node, f.value) for f in _frames(lambda b: mvp.decode_reply(b, checksum_mode=True), stream,
                                                     chunks)]
    want = [(f.kind, f.node, f.value) for f in (mvp.decode_reply(r, checksum_mode=True)[1] for r in replies)]
    others = want[:k] + want[k + 1:]
    assert got in (others, want), f"frame {k} with bit {bit} flipped: decoded {got}, sent {want}"


@settings(max_examples=examples(200))
@given(data=st.data(), checksum_mode=st.booleans())
def test_mvp_truncated_frame_waits_then_completes(data, checksum_mode):
    reply = data.draw(value_replies(checksum_mode))[0]
    cut = data.draw(st.integers(0, len(reply) - 1))
    sd = StreamDecoder(lambda b: mvp.decode_reply(b, checksum_mode=checksum_mode))
    assert sd.feed(reply[:cut]) == []
    assert [f.raw for f in sd.feed(reply[cut:])] == [mvp.decode_reply(reply, checksum_mode=checksum_mode)[1].raw]
