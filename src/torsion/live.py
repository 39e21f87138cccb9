"""Live view of a run over the Foxglove WebSocket protocol (foxglove-sdk's server), ROS-free.

:class:`LiveServer` serves channels to any Foxglove client (the Foxglove app: open connection,
``ws://127.0.0.1:8765``):

- ``topic(name, msgtype)``: a channel of ROS 2 messages, ``cdr`` encoded with their ``ros2msg``
  schema (the full definition text a bag embeds: :class:`torsion.bag.MessageTypes`); its ``log``
  takes the serialized message as it came off DDS (a raw subscription), never re-serialized.
- ``/bode``: :class:`BodeView`, one JSON message per measured point: every point so far and the
  predicted curve (:func:`torsion.fr.compare.prediction`, what ``torsion bode --law`` draws), with
  ``log10_w`` beside each ``w_rad_s`` (a Foxglove plot has no logarithmic axis).

The server binds ``127.0.0.1`` unless told otherwise; each server has its own foxglove Context, so
two in one process never share channels. Channels are advertised when made: a client that connects
later sees them all. ``watched()`` is the set of topics some client subscribes to (the SDK's
listener, from its own threads), so a caller takes from DDS only what somebody watches.
"""
from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

import foxglove
import foxglove.websocket
import numpy as np

from torsion.bag import MessageTypes
from torsion.bag.msgdefs import normalize

DEFAULT_PORT = 8765
BODE_TOPIC = "/bode"
#: foxglove-sdk's per-client queue of outgoing messages (its default 1024); the oldest is dropped when
#: full: at 1 kHz State plus the other topics this is ~4 s of a stalled client
DEFAULT_BACKLOG = 4096

_POINT_FIELDS = ("point_index", "w_rad_s", "log10_w", "gain_db", "phase_deg", "model_gain_db", "model_phase_deg",
                 "gain_error_db", "phase_error_deg", "amplitude", "coherence", "quality_db")
BODE_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "torsion/Bode",
    "description": "the sweep's measured points so far and the predicted response (gain dB, phase deg, w rad/s)",
    "properties": {
        "points": {"type": "array", "items": {"type": "object", "properties": {
            k: {"type": "number"} for k in _POINT_FIELDS}}},
        "prediction": {"type": "array", "items": {"type": "object", "properties": {
            k: {"type": "number"} for k in ("w_rad_s", "log10_w", "gain_db", "phase_deg")}}},
        "model": {"type": "string"},
        "how": {"type": "string"},
        "input_signal": {"type": "string"},
        "output_signal": {"type": "string"},
    },
}


class LiveServer:
    """A Foxglove WebSocket server with ROS 2 (ros2msg/cdr) and JSON channels."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT, *, name: str = "torsion bench",
                 types: MessageTypes | None = None, backlog: int = DEFAULT_BACKLOG) -> None:
        self.context = foxglove.Context()
        self.types = types or MessageTypes()
        self.channels: dict[str, foxglove.Channel] = {}
        self._lock = threading.Lock()
        self._watchers: dict[str, set[int]] = {}
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                                message_backlog_size=backlog, server_listener=_Watchers(self))
        except Exception as err:  # noqa: BLE001 - the SDK raises a plain RuntimeError (e.g. address in use)
            raise OSError(f"live view: cannot serve on {host}:{port}: {err}") from err

    @property
    def port(self) -> int:
        return int(self.server.port)

    def watched(self) -> set[str]:
        """The topics at least one client subscribes to now."""
        with self._lock:
            return {t for t, ids in self._watchers.items() if ids}

    def topic(self, name: str, msgtype: str) -> Callable[[bytes, int | None], None]:
        """A ``cdr`` channel of ``msgtype`` on ``name``; returns its ``log(cdr, log_time_ns)``."""
        full = normalize(msgtype)
        schema = foxglove.Schema(name=full, encoding="ros2msg", data=self.types.definition(full).encode())
        ch = foxglove.Channel(name, schema=schema, message_encoding="cdr", context=self.context)
        self.channels[name] = ch
        log: Callable[[bytes, int | None], None] = ch.base.log   # bytes as they are: no JSON or type check
        return log

    def json_topic(self, name: str, schema: dict[str, Any]) -> foxglove.Channel:
        ch = foxglove.Channel(name, schema=schema, message_encoding="json", context=self.context)
        self.channels[name] = ch
        return ch

    def close(self) -> None:
        self.server.stop()


class _Watchers(foxglove.websocket.ServerListener):
    """Who subscribes to what (called from the server's own threads)."""

    def __init__(self, live: LiveServer) -> None:
        self.live = live

    def on_subscribe(self, client: foxglove.websocket.Client, channel: foxglove.websocket.ChannelView) -> None:
        with self.live._lock:
            self.live._watchers.setdefault(channel.topic, set()).add(client.id)

    def on_unsubscribe(self, client: foxglove.websocket.Client, channel: foxglove.websocket.ChannelView) -> None:
        with self.live._lock:
            self.live._watchers.get(channel.topic, set()).discard(client.id)


class BodeView:
    """The sweep's points as they are measured, against a predicted response (complex, of w rad/s).

    ``point(fields)`` adds a FrequencyPoint's fields (a point_index at or below the last one starts a
    new sweep) and returns the message for ``/bode``: every point with the model's gain and phase at
    its frequency (the phase on the measured branch), and the predicted curve over [w_lo, w_hi] and the
    points, its phase on the branch of the first point.
    """

    def __init__(self, response: Callable[[Any], Any] | None, w_lo_rad_s: float, w_hi_rad_s: float, *,
                 model: str = "", how: str = "", n: int = 400) -> None:
        self.response, self.w_lo, self.w_hi, self.n = response, float(w_lo_rad_s), float(w_hi_rad_s), n
        self.model, self.how = model, how
        self.points: list[dict[str, Any]] = []
        self._io = ("", "")

    def point(self, fields: dict[str, Any]) -> dict[str, Any]:
        from torsion.fr.compare import compare, dense
        if self.points and int(fields["point_index"]) <= self.points[-1]["point_index"]:
            self.points = []
        w = float(fields["w_rad_s"])
        p: dict[str, Any] = {"point_index": int(fields["point_index"]), "w_rad_s": w, "log10_w": math.log10(w),
                             "gain_db": float(fields["gain_db"]), "phase_deg": float(fields["phase_deg"]),
                             "amplitude": float(fields["amplitude"]), "coherence": float(fields["coherence"]),
                             "quality_db": float(fields["quality_db"])}
        if self.response is not None:
            c = compare([w], [p["gain_db"]], [p["phase_deg"]], np.asarray(self.response(np.array([w]))))
            p.update(model_gain_db=float(c["model_gain_db"][0]), gain_error_db=float(c["gain_error_db"][0]),
                     model_phase_deg=p["phase_deg"] - float(c["phase_error_deg"][0]),
                     phase_error_deg=float(c["phase_error_deg"][0]))
        self.points.append(p)
        self._io = (str(fields.get("input_signal", "")), str(fields.get("output_signal", "")))
        curve: list[dict[str, float]] = []
        if self.response is not None:
            ws = [q["w_rad_s"] for q in self.points]
            first = self.points[0]
            d = dense(self.response, min(self.w_lo, *ws), max(self.w_hi, *ws), ws, n=self.n,
                      phase_at_deg=(first["w_rad_s"], first["model_phase_deg"]))
            curve = [_finite({"w_rad_s": float(a), "log10_w": math.log10(a), "gain_db": float(g),
                              "phase_deg": float(f)}) for a, g, f in zip(d["w_rad_s"], d["gain_db"], d["phase_deg"])]
        return {"points": [_finite(q) for q in self.points], "prediction": curve, "model": self.model,
                "how": self.how, "input_signal": self._io[0], "output_signal": self._io[1]}


def _finite(d: dict[str, Any]) -> dict[str, Any]:
    """JSON has no NaN: a non-finite number is left out (a point's missing figure)."""
    return {k: v for k, v in d.items() if not (isinstance(v, float) and not math.isfinite(v))}


__all__ = ["LiveServer", "BodeView", "BODE_SCHEMA", "BODE_TOPIC", "DEFAULT_PORT", "DEFAULT_BACKLOG"]
