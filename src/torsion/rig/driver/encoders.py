"""The encoder cycle: both AD4-B read at once, pipelined, turned into one :class:`RigSample` per cycle.

Each cycle discards stray input on both encoder ports, sends ``01`` to both at
the same instant and reads both 4-byte counts as they arrive (non-blocking
I/O, select), so a cycle lasts one encoder transaction (5 bytes on the wire,
5.2 ms at 9600 baud, plus the adapter's turnaround), not two, and neither
encoder waits for the other. The next reads go out as soon as both replies
are in, and the counts become a sample while those are on the wire (with
``period_s``, the next reads wait for the period instead).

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
"""
from __future__ import annotations

import select
import time
from typing import cast

from torsion.rig import ad4, mvp
from torsion.rig.driver.samples import RigSample
from torsion.rig.driver.shared import Shared
from torsion.rig.encoder import EncoderGeometry, PolyEstimator, Unwrapper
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
        self.geometry = (EncoderGeometry(cfg.motor_cpr, 4, cfg.gear_ratio), EncoderGeometry(cfg.load_cpr, 4, 1.0))
        self.unwrap = tuple(Unwrapper(ad4.COUNTER_MODULUS) for _ in range(2))
        self.estimators = tuple(PolyEstimator(cfg.velocity_window) for _ in range(2))
        self.resync: set[str] = set()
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
                if name in self.resync:
                    # after a timeout or a corrupt read the rest of a late reply may still be on
                    # its way: let the line go quiet, then drop it, so the next reply is aligned
                    time.sleep(4 * port.byte_s + 1e-3)
                    self.resync.discard(name)
                port.discard_input()
                t_write = port.write(ad4.encode_read_position())
                pending[port.fileno()] = (name, port, t_write)
            except LinkError as err:
                self.d.link_down(name, str(err))
        return pending

    def _finish_reads(self, pending: dict[int, tuple[str, SerialPort, float]]
                      ) -> dict[str, tuple[int, float] | None]:
        """Read both replies as they come (non-blocking I/O, select); None where none came."""
        d, cfg = self.d, self.d.cfg
        pending = dict(pending)
        out: dict[str, tuple[int, float] | None] = {n: None for n in ENCODERS}
        bufs: dict[str, bytes] = {name: b"" for name, _, _ in pending.values()}
        deadline = d.clock() + cfg.encoder_timeout_s()
        def decode(b: bytes) -> tuple[int, ad4.Ad4Reply | Junk | None]:
            return ad4.decode_reply(b, "read_position", byte3=cfg.byte3)
        while pending:
            # past the deadline, still take what has arrived (this thread may have been
            # descheduled): only a reply that is really missing is a timeout
            left = max(deadline - d.clock(), 0.0)
            ready = select.select(list(pending), [], [], left)[0]
            if not ready:
                break
            for fd in ready:
                name, port, t_write = pending[fd]
                try:
                    bufs[name] += port.read_available()
                except LinkError as err:
                    del pending[fd]
                    d.link_down(name, str(err))
                    continue
                while bufs[name]:
                    used, frame = decode(bufs[name])
                    if used == 0:
                        break
                    bufs[name] = bufs[name][used:]
                    if isinstance(frame, Junk):
                        port.count_junk(frame)
                    elif frame is not None:
                        port.counters.replies += 1
                        out[name] = (cast(int, frame.count), t_write + port.byte_s)  # read_position has one
                        d.timeouts_in_row[name] = 0
                        del pending[fd]
                        break
        for name, port, _ in pending.values():
            port.counters.timeouts += 1
            self.resync.add(name)
            d.timeouts_in_row[name] += 1
            if d.timeouts_in_row[name] >= cfg.lost_after_timeouts:
                port.lose(f"{name}: {d.timeouts_in_row[name]} replies in a row timed out")
                d.link_down(name, port.last_error)
        return out

    # --- the loop -------------------------------------------------------------------
    def run(self) -> None:
        """Pipelined: the next reads go out as soon as the last replies are in, and the
        sample is computed and published while they are on the wire (with ``period_s``,
        the next reads wait for the period instead)."""
        d, cfg = self.d, self.d.cfg
        pending = self._start_reads()
        t_start = d.clock()
        while d.running:
            got = self._finish_reads(pending)
            if not cfg.period_s:
                pending, t_start = self._start_reads(), d.clock()
            d.counters.cycles += 1
            m, ld = got["motor_encoder"], got["load_encoder"]
            if m is None or ld is None or not self._publish(m, ld):
                d.counters.missed_cycles += 1
                if not all(d.ports[n].is_open for n in ENCODERS):
                    time.sleep(0.005)  # reconnecting: do not spin
            if cfg.period_s:
                rest = t_start + cfg.period_s - d.clock()
                if rest > 0:
                    time.sleep(rest)
                pending, t_start = self._start_reads(), d.clock()

    def _publish(self, m: tuple[int, float], ld: tuple[int, float]) -> bool:
        d, cfg = self.d, self.d.cfg
        t = 0.5 * (m[1] + ld[1])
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
                d.counters.implausible_reads += 1
                self.resync.add(ENCODERS[j])
                return False
            totals.append(total)
        self._last_t_accept = [m[1], ld[1]]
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
        return True


__all__ = ["EncoderCycle", "ENCODERS"]
