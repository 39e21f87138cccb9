"""torsion bench soak's per-period figures from a bag: counts, lost sample indices, interval jitter."""
from __future__ import annotations

import numpy as np
from bagmsgs import T0_NS, state_cdr, types  # noqa: F401 (types: fixture)

from torsion.bag import BagWriter
from torsion.bench.soak import MESSAGE_RECORD_BYTES, _per_period


def _command_cdr(types, k: int) -> bytes:
    T = types.typestore.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id="")
    return bytes(types.typestore.serialize_cdr(T["torsion_msgs/msg/Command"](header=hdr, state_index=k, mode=0,
                                                                             value=0.0), "torsion_msgs/msg/Command"))


def test_per_period_counts_gaps_and_jitter(tmp_path, types):
    bag = tmp_path / "soak"
    jitter_ns = np.array([0, 0, 250_000, 0] * 500)            # every 4th interval 0.25 ms late... and back
    t = T0_NS + np.arange(2000) * 1_000_000 + jitter_ns
    lost = {700, 701, 1500}
    with BagWriter(bag, types=types) as w:
        w.add_topic("/state", "torsion_msgs/msg/State")
        w.add_topic("/command", "torsion_msgs/msg/Command")
        for k in range(2000):
            if k not in lost:
                w.write("/state", int(t[k]), state_cdr(types, k))
            w.write("/command", int(t[k]) + 10_000, _command_cdr(types, k))
    rows, tot = _per_period(bag, 1.0, 1e-3)
    assert len(rows) == 2 and sum(r["state"] for r in rows) == 2000 - len(lost)
    assert tot["lost_state"] == len(lost) and tot["lost_command"] == 0 and tot["state_first"] == 0
    # intervals of 1.25 ms and 0.75 ms (|dev| 250 us) on half of them: p99 250 us; a lost sample leaves one long
    # interval in its period (samples 699 -> 702: 3 ms, dev >= 1750 us; 1499 -> 1501: 2 ms, dev >= 750 us)
    assert all(abs(r["p99_us"] - 250.0) < 1.0 for r in rows), rows
    assert rows[0]["max_us"] >= 1750.0 - 1.0 and rows[1]["max_us"] >= 750.0 - 1.0, rows
    assert tot["bag_expected_bytes"] > 0 and tot["bag_bytes"] > tot["bag_expected_bytes"] * 0.5
    assert MESSAGE_RECORD_BYTES == 31
