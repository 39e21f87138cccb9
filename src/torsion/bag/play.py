"""What the player node does, without ROS: which topics, when each message goes out.

:class:`Player` turns a bag into a time-ordered stream of :class:`PlayEvent`
(``kind`` 'message' or 'clock'), each with the wall time offset (s, from the
start of playback) at which it is due. The node sleeps until each event is due
and publishes it raw (or publishes ``/clock``); time is an argument here, so
tests check the schedule without ROS.

Timing: a message logged at ``t`` goes out at ``(t - t_first - start_offset) / rate``
(``rate`` = 1: original timing); ``rate <= 0`` means as fast as possible (every
offset 0). ``loop`` repeats the bag, each pass after the previous one's last
message. ``/clock`` carries the bag time (log time): one event before each
message when the bag time moved by at least ``clock_period_s`` and, between
sparse messages, one every ``clock_period_s`` of bag time.
"""
from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from rosbags.interfaces import Qos

from . import metadata as md
from .errors import BagError
from .reader import Bag

CLOCK_TOPIC = "/clock"


@dataclass(frozen=True)
class PlayTopic:
    bag_name: str
    out_name: str
    msgtype: str
    qos: list[Qos]  # rosbags Qos profiles offered when recorded


@dataclass(frozen=True)
class PlayEvent:
    wall_s: float        # when it is due, s after playback started
    kind: str            # 'message' or 'clock'
    bag_time_ns: int     # log time of the message; the /clock value
    topic: str = ""      # output topic name (after remapping)
    cdr: bytes = b""


class Player:
    """Schedule of a bag's playback (see module docstring).

    Args:
        bag: folder or lone .mcap.
        topics: bag topic names to play (empty = all).
        remap: bag topic name -> output name.
        rate: playback speed factor; <= 0: as fast as possible.
        loop: repeat forever.
        start_offset_s: skip this much bag time from the first message.
        clock: emit /clock events (a recorded /clock topic is then not played).
        clock_period_s: bag-time period of /clock events.
    """

    def __init__(self, bag: str | os.PathLike[str], topics: Sequence[str] = (), remap: Mapping[str, str] | None = None,
                 rate: float = 1.0, loop: bool = False, start_offset_s: float = 0.0, clock: bool = True,
                 clock_period_s: float = 0.01) -> None:
        if start_offset_s < 0:
            raise BagError(f"start_offset_s must be >= 0, got {start_offset_s}")
        if clock and clock_period_s <= 0:
            raise BagError(f"clock_period_s must be > 0, got {clock_period_s}")
        self.bag = Bag(bag)
        self.rate = float(rate)
        self.loop = bool(loop)
        self.clock = bool(clock)
        self.clock_period_ns = int(clock_period_s * 1e9)
        self.start_ns, self.end_ns = self.bag.time_range_ns()
        self.offset_ns = int(start_offset_s * 1e9)
        available = self.bag.topics()
        wanted = [self.bag.resolve(t) for t in topics] if topics else list(available)
        unknown = [t for t in wanted if t not in available]
        if unknown:
            raise BagError(f"topic(s) {unknown} not in {self.bag.path}; it has {sorted(available)}")
        remap = {self.bag.resolve(k): v for k, v in (remap or {}).items()}
        self.topics: list[PlayTopic] = []
        for name in wanted:
            if self.clock and name == CLOCK_TOPIC:
                continue
            t = available[name]
            qos = md.to_qos_list(t["offered_qos_profiles"]) if t["offered_qos_profiles"] else [md.default_qos()]
            self.topics.append(PlayTopic(name, remap.get(name, name), t["type"], qos))
        self._out = {t.bag_name: t.out_name for t in self.topics}

    def _wall(self, t_ns: int, pass_offset_ns: int) -> float:
        if self.rate <= 0:
            return 0.0
        return (t_ns - self.start_ns - self.offset_ns + pass_offset_ns) / 1e9 / self.rate

    def events(self) -> Iterator[PlayEvent]:
        """Playback events in due order (endless with ``loop``)."""
        span = max(0, self.end_ns - self.start_ns - self.offset_ns)
        pass_offset = 0
        first_from = self.start_ns + self.offset_ns
        while True:
            last_clock: int | None = None
            n = 0
            for m in self.bag.messages(list(self._out), start_ns=first_from):
                n += 1
                t = m.log_time_ns
                if self.clock:
                    if last_clock is not None and self.rate > 0:
                        tick = last_clock + self.clock_period_ns
                        while tick < t:
                            yield PlayEvent(self._wall(tick, pass_offset), "clock", tick)
                            last_clock = tick
                            tick += self.clock_period_ns
                    if last_clock is None or t - last_clock >= self.clock_period_ns or t < last_clock:
                        yield PlayEvent(self._wall(t, pass_offset), "clock", t)
                        last_clock = t
                yield PlayEvent(self._wall(t, pass_offset), "message", t, self._out[m.topic], m.cdr)
            if not self.loop or n == 0:
                return
            pass_offset += span + self.clock_period_ns


__all__ = ["Player", "PlayEvent", "PlayTopic", "CLOCK_TOPIC"]
