"""The encoder cycle: both AD4-B read at once, pipelined, turned into one :class:`RigSample` per cycle.

Each cycle discards stray input on both encoder ports, sends ``01`` to both at
the same instant and reads both 4-byte counts as they arrive (non-blocking
I/O, select), so a cycle lasts one encoder transaction (5 bytes on the wire,
5.2 ms at 9600 baud, plus the adapter's turnaround), not two, and neither
encoder waits for the other. The next reads go out as soon as both replies
are in, and the counts become a sample while those are on the wire (with
``period_s``, the next reads wait for the next deadline: cycles ``period_s`` apart on average).

Sample time: the AD4-B latches when the command byte has arrived, so a read's
latch time is the write time plus one byte time; the sample time is the mean
over the two encoders and ``dt_s`` the difference between consecutive samples
(the first sample carries the nominal cycle).

Angles and rates: 24-bit unwrapping (:class:`~torsion.rig.encoder.Unwrapper`)
with a speed bound: a read implying more than ``max_speed_rad_s`` over twice
the estimated interval + 2 ms is rejected as corrupt and the port
resynchronized (the interval to the last accepted read grows with each
rejection, so a real fast move is accepted a cycle later); velocity and
acceleration from :class:`~torsion.rig.encoder.PolyEstimator` (quadratic
least squares over the last ``velocity_window`` samples at their times).

Late replies: a reply can come after its request timed out (the device or its
adapter stalled), i.e. after the next request went out, just ahead of that
request's own reply. A port is out of step after a timeout or a rejected read:
its next reply is taken only once the line has gone quiet, and only if whole
replies came (the AD4-B answers in order: the newest is this request's, the
ones before it are counted as ``late_replies`` and dropped); anything else is
dropped and the port stays out of step. A reply with bytes beyond it is
ambiguous (garbage ahead of it, or a late reply) and dropped too.
"""
from __future__ import annotations

import select
import time
from typing import cast

from torsion.rig import ad4, mvp
from torsion.rig.driver.samples import RigSample
from torsion.rig.driver.shared import Shared
from torsion.rig.encoder import PolyEstimator, Unwrapper
from torsion.rig.errors import LinkError, ReplyTimeout
from torsion.rig.frames import Junk
from torsion.rig.link import SerialPort

_F2 = tuple[float, float]  # (motor, load)


ENCODERS = ("motor_encoder", "load_encoder")


class EncoderCycle:
    """The cycle thread's body (``run``) and state; ``d`` is the driver that owns ports, lock and gate."""

    def __init__(self, d: Shared) -> None:
        self.d = d
        cfg = d.cfg
        self.geometry = cfg.geometry()
        self.unwrap = tuple(Unwrapper(ad4.COUNTER_MODULUS) for _ in range(2))
        self.estimators = tuple(PolyEstimator(cfg.velocity_window) for _ in range(2))
        self.out_of_step: set[str] = set()   # ports whose next reply must be told apart from late ones
        self.sample_times_s: list[float] = []   # recent sample times (monotonic), for the rate
        self.last_sample_s: float | None = None
        self._index = 0
        self._last_t: float | None = None
        self._last_t_accept: list[float | None] = [None, None]

    def port_reopened(self, name: str) -> None:
        """After a reconnect: the counter kept counting while the link was down, so the next delta spans
        the gap (right while the motion stayed under 2**23 counts); the estimator's window restarts so
        no velocity is fitted across the gap. Called with the driver's lock held."""
        j = ENCODERS.index(name)
        self.estimators[j].reset()
        self._last_t_accept[j] = None

    # --- I/O ----------------------------------------------------------------------
    def _connect(self, name: str, port: SerialPort) -> bool:
        """Open (with backoff) and ping; True when the AD4-B answered."""
        if not self.d.open_port(name):
            return False
        try:  # an AD4-B answers a ping: proves the device and the baud
            port.discard_input()
            port.write(ad4.encode_ping())
            port.read_frame(lambda b: ad4.decode_reply(b, "ping"), self.d.cfg.encoder_timeout_s())
        except ReplyTimeout:
            port.lose(f"{name}: no answer to ping at {port.baud} baud")
            self.d.port_failed(name)
            return False
        except LinkError:
            self.d.port_failed(name)
            return False
        self.d.link_up(name)
        return True

    def _start_reads(self) -> dict[int, tuple[str, SerialPort, float]]:
        """Ask both AD4-B at once (discard stray input, send ``01``); returns what is pending."""
        pending: dict[int, tuple[str, SerialPort, float]] = {}
        for name in ENCODERS:
            port = self.d.ports[name]
            if not port.is_open and not self._connect(name, port):
                continue
            try:
                if name in self.out_of_step:
                    # after a timeout or a corrupt read the rest of a late reply may still be on
                    # its way: let the line go quiet, then drop it (what comes later still is
                    # told apart by _settle_out_of_step)
                    time.sleep(4 * port.byte_s + 1e-3)
                port.discard_input()
                t_write = port.write(ad4.encode_read_position())
                pending[port.fileno()] = (name, port, t_write)
            except LinkError as err:
                self.d.link_down(name, str(err))
        return pending

    def _decode(self, b: bytes) -> tuple[int, ad4.Ad4Reply | Junk | None]:
        return ad4.decode_reply(b, "read_position", byte3=self.d.cfg.byte3)

    @staticmethod
    def quiet_s(port: SerialPort) -> float:
        """How long the line must stay silent after a reply before an out-of-step port's reply is
        taken: a device answers queued requests back to back (at most a turnaround apart)."""
        return 2 * port.byte_s + 1e-3

    def _finish_reads(self, pending: dict[int, tuple[str, SerialPort, float]]
                      ) -> dict[str, tuple[int, float] | None]:
        """Read both replies as they come (non-blocking I/O, select); None where none came, or
        where what came cannot be told to be the reply to this request."""
        d, cfg = self.d, self.d.cfg
        pending = dict(pending)
        out: dict[str, tuple[int, float] | None] = dict.fromkeys(ENCODERS)
        bufs: dict[str, bytes] = {name: b"" for name, _, _ in pending.values()}
        quiet_until: dict[int, float] = {}   # out-of-step ports with a whole reply in
        timed_out: list[tuple[str, SerialPort]] = []
        deadline = d.clock() + cfg.encoder_timeout_s()
        last_word = deadline + cfg.encoder_timeout_s()   # a babbling line is decided by then
        n_reply = ad4.REPLY_LEN["read_position"]
        while pending:
            # past the deadline, still take what has arrived (this thread may have been
            # descheduled): only a reply that is really missing is a timeout
            wait_until = min(quiet_until.get(fd, deadline) for fd in pending)
            ready = select.select(list(pending), [], [], max(wait_until - d.clock(), 0.0))[0]
            now = d.clock()
            for fd in ready:
                name, port, t_write = pending[fd]
                try:
                    bufs[name] += port.read_available()
                except LinkError as err:
                    del pending[fd]
                    quiet_until.pop(fd, None)
                    d.link_down(name, str(err))
                    continue
                if name in self.out_of_step:
                    if len(bufs[name]) >= n_reply:   # a reply's worth: wait for the line to go quiet
                        quiet_until[fd] = min(now + self.quiet_s(port), last_word)
                    continue
                while bufs[name]:
                    used, frame = self._decode(bufs[name])
                    if used == 0:
                        break
                    bufs[name] = bufs[name][used:]
                    if isinstance(frame, Junk):
                        port.count_junk(frame)
                    elif frame is not None:
                        del pending[fd]
                        d.timeouts_in_row[name] = 0
                        if bufs[name]:
                            # more bytes than one reply: garbage ahead of it or a late reply, so
                            # these 4 bytes need not be this request's count; drop, resynchronize
                            port.counters.bad_frames += 1
                            port.counters.garbage_bytes += len(bufs[name])
                            self.out_of_step.add(name)
                        else:
                            port.counters.replies += 1
                            out[name] = (cast(int, frame.count), t_write + port.byte_s)  # read_position has one
                        break
            if ready:
                continue
            for fd in [fd for fd, t in quiet_until.items() if t <= now]:
                name, port, t_write = pending.pop(fd)
                del quiet_until[fd]
                out[name] = self._settle_out_of_step(name, port, bufs[name], t_write)
            if now >= deadline:
                for fd in [fd for fd in pending if fd not in quiet_until]:
                    name, port, _ = pending.pop(fd)
                    timed_out.append((name, port))
        for name, port in timed_out:
            port.counters.timeouts += 1
            self.out_of_step.add(name)
            d.timeouts_in_row[name] += 1
            if d.timeouts_in_row[name] >= cfg.lost_after_timeouts:
                port.lose(f"{name}: {d.timeouts_in_row[name]} replies in a row timed out")
                d.link_down(name, port.last_error)
        return out

    def _settle_out_of_step(self, name: str, port: SerialPort, buf: bytes, t_write: float
                            ) -> tuple[int, float] | None:
        """An out-of-step port's bytes once its line went quiet. After a timeout the late reply
        (or several) may arrive after the next request was sent, just ahead of that request's
        own reply: the AD4-B answers in order, so whole replies mean the newest is this
        request's (the others are counted as late and dropped) and the port is in step again;
        anything else (a partial or garbled reply) is dropped and the port stays out of step."""
        n_reply = ad4.REPLY_LEN["read_position"]
        self.d.timeouts_in_row[name] = 0   # the device answers
        if len(buf) % n_reply == 0:
            _, frame = self._decode(buf[-n_reply:])
            if isinstance(frame, ad4.Ad4Reply):
                port.counters.replies += 1
                port.counters.late_replies += len(buf) // n_reply - 1
                self.out_of_step.discard(name)
                return cast(int, frame.count), t_write + port.byte_s
        port.counters.bad_frames += 1
        port.counters.garbage_bytes += len(buf)
        return None

    # --- the loop -------------------------------------------------------------------
    def run(self) -> None:
        """Pipelined: the next reads go out as soon as the last replies are in, and the
        sample is computed and published while they are on the wire (with ``period_s``,
        the next reads wait for the period instead). The reads are checked (unwrapped,
        speed bound) before the next ones go out, so a port whose read was rejected is
        resynchronized before its next request, not one request later."""
        d, cfg = self.d, self.d.cfg
        pending = self._start_reads()
        t_start = d.clock()
        while d.running:
            got = self._finish_reads(pending)
            m, ld = got["motor_encoder"], got["load_encoder"]
            totals = self._unwrap(m, ld) if m is not None and ld is not None else None
            if not cfg.period_s:
                pending, t_start = self._start_reads(), d.clock()
            d.counters.cycles += 1
            if m is None or ld is None or totals is None:
                d.counters.missed_cycles += 1
                if not all(d.ports[n].is_open for n in ENCODERS):
                    time.sleep(0.005)  # reconnecting: do not spin
            else:
                self._publish(m, ld, totals)
            if cfg.period_s:
                # absolute deadlines: the cycles start period_s apart on average (a relative sleep
                # added each cycle's overhead: a 7.2 ms median for 7 ms); after an overrun the next
                # cycle starts at once and the schedule restarts from it (no burst to catch up)
                t_next = t_start + cfg.period_s
                rest = t_next - d.clock()
                if rest > 0:
                    time.sleep(rest)
                    t_start = t_next
                else:
                    t_start = d.clock()
                pending = self._start_reads()

    def _unwrap(self, m: tuple[int, float], ld: tuple[int, float]) -> list[int] | None:
        """Both reads unwrapped, or None when one is rejected by the speed bound (that port is
        then resynchronized)."""
        cfg = self.d.cfg
        totals = []
        for j, (raw, tl) in enumerate((m, ld)):
            u = self.unwrap[j]
            last = self._last_t_accept[j]
            if u.last_raw is not None and last is not None:
                # the latch times are estimates (write time + 1 byte): allow twice the estimated
                # interval + 2 ms; after a rejection the interval to the last accepted read grows,
                # so a true fast move is accepted a cycle later (no lock-out)
                span = 2.0 * (tl - last) + 2e-3
                u.max_delta = int(cfg.max_speed_rad_s * self.geometry[j].counts_per_rad * span) + 8
            else:
                u.max_delta = 0
            total = u.update(raw)
            if total is None:
                self.d.counters.implausible_reads += 1
                self.out_of_step.add(ENCODERS[j])
                return None
            totals.append(total)
        self._last_t_accept = [m[1], ld[1]]
        return totals

    def _publish(self, m: tuple[int, float], ld: tuple[int, float], totals: list[int]) -> None:
        d, cfg = self.d, self.d.cfg
        t = 0.5 * (m[1] + ld[1])
        pos = tuple(self.geometry[j].angle_rad(totals[j]) for j in range(2))
        vel, acc = zip(*(self.estimators[j].update(t, pos[j]) for j in range(2)))
        with d.lock:
            index = self._index
            self._index += 1
            d.gate.latest_index = index
            duty = d.drive_state["word_sent"]
        duty_f = mvp.word_to_duty(duty) if (duty is not None and d.drive_state["enabled_sent"]) else 0.0
        # the first sample has no predecessor: it carries the nominal cycle (never 0, which
        # consumers would divide by); every later one the measured interval
        dt = cfg.nominal_period_s() if self._last_t is None else t - self._last_t
        self._last_t = t
        self.sample_times_s.append(t)
        if len(self.sample_times_s) > 20000:
            del self.sample_times_s[:10000]
        self.last_sample_s = t
        d.counters.samples += 1
        d.on_sample(RigSample(index, t, d.wall_offset_ns + int(t * 1e9), dt, cast(_F2, pos), cast(_F2, tuple(vel)),
                              cast(_F2, tuple(acc)), duty_f, duty_f * cfg.supply_voltage,
                              cast("tuple[int, int]", tuple(totals))))


__all__ = ["EncoderCycle", "ENCODERS"]
