"""Real serial I/O (pyserial) against the emulator on pseudo-terminals, no ROS.

The emulator runs in its own process. Byte timing is the point of the first
tests (real bauds); elsewhere the bauds are raised where they are not the point.
"""
import contextlib
import time

import numpy as np
import pytest
import serial

from torsion.rig import ad4, mvp
from torsion.rig.driver import DriverConfig, RigDriver
from torsion.rig.emulator import EmulatorProcess
from torsion.rig.errors import ReplyTimeout
from torsion.rig.link import SerialPort


def _config(emu: EmulatorProcess, encoder_baud: int = 38400, **kw) -> DriverConfig:
    """The driver on the emulator's three ports (drive at 115200 baud)."""
    return DriverConfig(motor_port=emu.info["motor_encoder"], load_port=emu.info["load_encoder"],
                        drive_port=emu.info["drive"], encoder_baud=encoder_baud, drive_baud=115200, **kw)


@contextlib.contextmanager
def _running(emu: EmulatorProcess, **kw):
    """A started driver on the emulator's ports (``_config``'s options) and the list its samples go to;
    stopped on leaving."""
    samples = []
    drv = RigDriver(_config(emu, **kw), samples.append)
    drv.start()
    try:
        yield drv, samples
    finally:
        drv.stop()


def _hold(drv: RigDriver, samples: list, duty: float, seconds: float, each=None) -> float:
    """Command ``duty`` answering the latest sample every 10 ms for ``seconds`` (``each(elapsed_s)``
    after each command); returns the monotonic time it began."""
    t0 = time.monotonic()
    while (elapsed := time.monotonic() - t0) < seconds:
        if samples:
            drv.command(2, duty, samples[-1].index)
        if each is not None:
            each(elapsed)
        time.sleep(0.01)
    return t0


def roundtrips_ms(port: SerialPort, request: bytes, decode, n: int) -> np.ndarray:
    out = []
    for _ in range(n):
        port.discard_input()
        t = port.write(request)
        port.read_frame(decode, 0.1)
        out.append((time.monotonic() - t) * 1e3)
    return np.array(out)


def test_byte_time_and_turnaround_at_the_real_bauds(tmp_path):
    with EmulatorProcess("--encoder-turnaround-s", "0.0005", folder=tmp_path) as emu:
        enc = SerialPort("m", emu.info["motor_encoder"], 9600)
        drv = SerialPort("d", emu.info["drive"], 38400)
        assert enc.try_open() and drv.try_open()
        rt = roundtrips_ms(enc, ad4.encode_read_position(), lambda b: ad4.decode_reply(b, "read_position"), 20)
        # 1 + 4 bytes x 10 bits at 9600 baud = 5.208 ms, + 0.5 ms turnaround: never faster, and the
        # fastest of 20 (the one this process was not delayed on) within 1 ms of it
        assert rt.min() >= 5.70
        assert rt.min() < 5.71 + 1.0, rt
        rt = roundtrips_ms(drv, mvp.encode_request(1, "ST"), mvp.decode_reply, 20)
        # "1 ST\r" (5) + "\r\n0001 0100\r\n" (13) = 18 bytes at 38400 = 4.688 ms, + 0.2 ms turnaround
        assert rt.min() >= 4.88
        assert rt.min() < 4.89 + 1.0, rt
        enc.close(), drv.close()


def test_wrong_host_baud_gets_no_valid_reply(tmp_path):
    with EmulatorProcess(folder=tmp_path) as emu:
        enc = SerialPort("m", emu.info["motor_encoder"], 19200)
        assert enc.try_open()
        enc.write(ad4.encode_ping())
        with pytest.raises(ReplyTimeout):
            enc.read_frame(lambda b: ad4.decode_reply(b, "ping"), 0.05)
        enc.close()


def test_banner_node_filter_garbage_and_checksum_over_the_wire(tmp_path):
    with EmulatorProcess("--drive-baud", "115200", "--node", "7", folder=tmp_path) as emu:
        ser = serial.Serial(emu.info["drive"], 115200, timeout=0.2)  # opened before the drive "powers up" again
        port = SerialPort("d", emu.info["drive"], 115200)
        port.ser = ser
        port.write(b"3 ST\r")   # another node: silent
        with pytest.raises(ReplyTimeout):
            port.read_frame(mvp.decode_reply, 0.05)
        emu.fault(fault="garbage", port="drive", count=1)
        time.sleep(0.05)
        port.write(mvp.encode_request(7, "ST"))
        r = port.read_frame(mvp.decode_reply, 0.2)
        assert r.kind == "value" and r.node == 7 and r.value & mvp.ST_DISABLED
        assert port.counters.garbage_bytes >= 1
        emu.fault(fault="power_cycle", port="drive")    # the drive resets and prints its banner
        assert port.read_frame(mvp.decode_reply, 0.2).kind == "banner"
        port.write(b"7 CK 1\r")
        port.write(mvp.encode_request(7, "ST"))           # no checksum in CK 1 mode: rejected, silent
        with pytest.raises(ReplyTimeout):
            port.read_frame(lambda b: mvp.decode_reply(b, checksum_mode=True), 0.05)
        port.write(mvp.encode_request(7, "ST", checksum_mode=True))
        r = port.read_frame(lambda b: mvp.decode_reply(b, checksum_mode=True), 0.2)
        assert r.kind == "value" and r.node == 7
        ser.close()


def test_drive_power_cycle_is_noticed_and_the_duty_restored(tmp_path):
    with EmulatorProcess("--encoder-baud", "38400", "--drive-baud", "115200", folder=tmp_path) as emu:
        cycled: list[float] = []       # when the drive was power-cycled, emulator time

        def power_cycle(elapsed_s):
            if not cycled and elapsed_s > 0.5:
                emu.fault(fault="power_cycle", port="drive")
                cycled.append(time.monotonic() - emu.info["t0_monotonic_s"])

        with _running(emu, command_timeout_s=0.5, status_every_s=0.05) as (drv, samples):
            _hold(drv, samples, 0.3, 1.5, power_cycle)
        trace = emu.trace()
    t_cycle = cycled[0]
    assert drv.counters.drive_status_mismatch >= 1
    after = [r for r in trace if r.get("port") == "drive" and r["t_s"] > t_cycle and r.get("cmd") in ("W", "EN")]
    # within two status polls the drive is told the duty (0.3 -> word 614) and enabled again
    w = next(r for r in after if r["cmd"] == "W" and r["arg"] == 614)
    en = next(r for r in after if r["cmd"] == "EN")
    assert max(w["t_s"], en["t_s"]) - t_cycle < 0.2


def _constant_speed_run(tmp_path, run_s, emu_args, encoder_baud):
    emu_args = [*emu_args, "--encoder-baud", str(encoder_baud), "--drive-baud", "115200"]
    with EmulatorProcess(*emu_args, folder=tmp_path) as emu, \
            _running(emu, encoder_baud=encoder_baud, command_timeout_s=0.5) as (drv, samples):
        _hold(drv, samples, 1.0, run_s)
    counts = np.array([s.counts for s in samples], float)
    pos = np.array([s.position_rad for s in samples])
    t = np.array([s.t_s for s in samples])
    steady = (t > t[0] + 0.5) & (t < t[-1] - 0.1)   # settled, and before the stop sequence
    ts, ps = t[steady], pos[steady]
    w_ss = 24.0 / 0.042685
    # the mean speed over the steady part is exact however the sample times jitter
    for j in range(2):
        assert (ps[-1, j] - ps[0, j]) / (ts[-1] - ts[0]) == pytest.approx(w_ss, rel=0.01)
    # no jump: each step within 50 rad of w_ss * dt. The host's sample times are estimates (write
    # time + 1 byte); on a loaded 2-core machine the emulator process may latch 10+ ms late, which
    # is 5+ rad at this speed. A wrap error is a 2**24-count step: 3813 rad (motor), 10541 rad (load).
    err = np.abs(np.diff(ps, axis=0) - w_ss * np.diff(ts)[:, None])
    assert err.max() < 50.0, err.max()
    # the coupler twist (less the constant offset of the two initial counts) stays bounded: the
    # full-duty step (stall torque K_t V / R = 382 oz-in) rings the soft coupler by about
    # 382 * J_L / (J_a + J_L) / K_c = 4 rad, far below a wrap error of 3813 rad
    twist = pos[:, 0] - pos[:, 1]
    assert np.ptp(twist) < 20.0
    # corrupt reads (a late reply after a host stall) are rejected and resynchronized, never integrated
    assert drv.counters.implausible_reads <= 3
    return counts


def test_24_bit_wrap_over_a_long_constant_speed_run_gives_no_jump(tmp_path):
    # Full duty: the actuator settles at V/K_e = 562 rad/s, i.e. 562 * 27648 / (2 pi) = 2.47e6 motor
    # counts/s (the 24-bit counter wraps every 6.8 s) and 0.89e6 load counts/s. Both counters start
    # below their wrap (motor 2e6 counts, load 1e6) so that a 3.5 s run crosses it on both, and the
    # motor travels more than half the counter range (2**23) in the run.
    counts = _constant_speed_run(tmp_path, 3.5, ["--initial-motor-count", str((1 << 24) - 2_000_000),
                                                 "--initial-load-count", str((1 << 24) - 1_000_000)], 38400)
    assert counts[-1, 0] - counts[0, 0] > (1 << 23), "the run must cover more than half the counter range"
    assert counts[0, 0] < 0 < counts[-1, 0], "the motor counter must have wrapped"
    assert counts[0, 1] < 0 < counts[-1, 1], "the load counter must have wrapped"


def test_loop_diagnostics_say_ok_only_while_samples_arrive(tmp_path):
    """rig/loop is ok while samples arrive (with commands answering them); when the devices stop
    answering (the emulator process stopped with SIGSTOP) it is ERROR within a second, and ok again
    once they answer and a fresh command came."""
    import os
    import signal

    with EmulatorProcess("--encoder-baud", "38400", "--drive-baud", "115200", folder=tmp_path) as emu:
        cfg = _config(emu, command_timeout_s=0.5)
        samples = []
        drv = RigDriver(cfg, samples.append)
        loop = lambda: drv.health()[-1]  # noqa: E731
        assert loop()["level"] == 2 and loop()["message"].startswith("no data")   # before start
        drv.start()

        def run(seconds, watch=None):
            seen = []
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                if samples:
                    drv.command(2, 0.2, samples[-1].index)
                seen.append((time.monotonic(), loop()))
                time.sleep(0.02)
            return seen

        before = run(1.5)
        assert before[-1][1]["level"] == 0 and before[-1][1]["message"] == "ok"
        assert before[-1][1]["values"]["rate_hz"] > 50
        n = len(samples)
        os.kill(emu.proc.pid, signal.SIGSTOP)
        t_stop = time.monotonic()
        try:
            stopped = run(1.5)
        finally:
            os.kill(emu.proc.pid, signal.SIGCONT)
        assert len(samples) <= n + 2, "no samples while the devices are stopped"
        late = [h for t, h in stopped if t > t_stop + 1.0]
        assert late and all(h["level"] == 2 and h["message"] != "ok" for h in late), late[-1]
        after = run(4.0)
        drv.stop()
    assert len(samples) > n + 50 and after[-1][1]["message"] == "ok", after[-1][1]


@pytest.mark.long
def test_24_bit_wrap_real_bauds_from_zero_over_30_s(tmp_path):
    # 9600 baud, counters from 0: 30 s at 562 rad/s is 74e6 motor counts, 4.4 wraps of 2**24
    counts = _constant_speed_run(tmp_path, 30.0, [], 9600)
    assert counts[-1, 0] - counts[0, 0] > 4 * (1 << 24)


def test_random_dropped_bytes_garbage_and_stalls_are_counted_and_bounded(tmp_path):
    # 1 % of reply bytes dropped, 2 % of replies with a garbage prefix, 1 % of requests stalled 30 ms
    faults = ["--drop-rate", "0.01", "--garbage-rate", "0.02", "--stall-rate", "0.01", "--stall-s", "0.03"]
    # rt_priority as on a control PC (and in the node tests): what is counted here is the driver's
    # fault handling, not how much CPU a normal-priority thread gets on a loaded machine (at load
    # 11.6 one got 181 cycles in 3 s, 151 samples)
    with EmulatorProcess("--encoder-baud", "38400", "--drive-baud", "115200", *faults, "--seed", "3",
                         folder=tmp_path) as emu, \
            _running(emu, command_timeout_s=0.5, lost_after_timeouts=50, rt_priority=5) as (drv, samples):
        _hold(drv, samples, 0.5, 3.0)
        health = drv.health()
    cfg = drv.cfg
    enc = [drv.ports[n].counters for n in ("motor_encoder", "load_encoder")]
    assert sum(c.timeouts for c in enc) > 0 and sum(c.garbage_bytes for c in enc) > 0
    # every dropped byte costs a reply timeout (21 ms): the loop slows down but keeps going
    assert drv.counters.missed_cycles > 0 and drv.counters.implausible_reads > 0 and len(samples) > 200
    assert any(h["level"] == 1 for h in health if h["name"] != "rig/loop")   # WARN: counted faults
    # the stalled replies came late and were dropped as late, not taken for the next request's
    assert sum(c.late_replies for c in enc) > 0
    # What was published is consistent. Per step, each shaft moved no more than the plausibility
    # bound allows (max_speed over 2 x interval + 2 ms). A corrupt count inside that bound is not
    # detectable (the AD4 reply has no redundancy; README, known gaps), so the check on the run is
    # the mean speed, with room for one such count (the bound at the longest step, over the run).
    t = np.array([s.t_s for s in samples])
    pos = np.array([s.position_rad for s in samples])
    steady = t > t[0] + 0.5
    ts, ps = t[steady], pos[steady]
    dts = np.diff(ts)
    # A reply that comes after its request timed out (the 30 ms stalls) is told apart from the next
    # request's and dropped (counted as late); before that was so, such a count was published with the
    # next request's time, up to ~8 rad off at this speed (twice in one run). What is left: a garbage-
    # shifted count that falls inside the speed bound is not detectable (see above); allow one such
    # step, as the mean-speed check below allows one such count; never more.
    over = np.abs(np.diff(ps, axis=0)) > cfg.max_speed_rad_s * (2 * dts[:, None] + 2e-3) + 1e-3
    assert np.count_nonzero(over.any(axis=1)) <= 1, np.flatnonzero(over.any(axis=1))
    w_ss = 0.5 * 24.0 / 0.042685
    slack = cfg.max_speed_rad_s * (2 * np.median(dts) + 2e-3) / (w_ss * (ts[-1] - ts[0]))
    assert (ps[-1, 0] - ps[0, 0]) / (ts[-1] - ts[0]) == pytest.approx(w_ss, rel=0.01 + slack)


def test_a_reply_later_than_its_timeout_is_not_taken_for_the_next_requests(tmp_path):
    """The motor-side AD4-B stalls 60 ms (reply timeout 21 ms) eight times at constant speed: its late
    replies arrive after the driver has asked again, ahead of the new request's reply. They are counted
    as late and dropped; no published position is off. (Before, a late count was published with the
    next request's time: the twist jumped by 7-15 rad, 24 samples in such a run.)"""
    with EmulatorProcess("--encoder-baud", "38400", "--drive-baud", "115200", folder=tmp_path) as emu:
        stalls: list[float] = []

        def stall(elapsed_s):
            if elapsed_s > 1.5 and len(stalls) < 8 and time.monotonic() - (stalls or [0.0])[-1] > 0.25:
                emu.fault(fault="stall", port="motor_encoder", for_s=0.06)
                stalls.append(time.monotonic())

        with _running(emu, command_timeout_s=0.5, rt_priority=5) as (drv, samples):
            t0 = _hold(drv, samples, 0.5, 4.0, stall)
    c = drv.ports["motor_encoder"].counters
    assert len(stalls) == 8 and c.timeouts >= 8 and c.late_replies >= 8, c
    t = np.array([s.t_s for s in samples])
    pos = np.array([s.position_rad for s in samples])
    steady = t > t0 + 1.2
    assert np.count_nonzero(steady & (t > stalls[-1])) > 50, "the loop goes on after the stalls"
    # At 0.5 duty the actuator turns at ~281 rad/s and the coupler's twist is steady. Both encoders
    # are asked at the same instant, up to the host's scheduling between the two writes (a few ms
    # here; 14 ms would be 4 rad); a stale count would be 7-15 rad off.
    twist = pos[steady, 0] - pos[steady, 1]
    dev = np.abs(twist - np.median(twist))
    assert dev.max() < 4.0, (dev.max(), np.round(t[steady][dev > 4.0] - t0, 3), np.round(np.array(stalls) - t0, 3))
