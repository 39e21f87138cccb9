"""The whole rig on pseudo-terminals: two AD4-B readers and one MVP 2001 (docs/rig-protocols.md).

The ``emulator`` command (``python -m torsion.rig.emulator``, or the
``torsion_rig_driver`` package's ``emulator`` executable): options, real-time
priority, the port list printed and written to ``--ports-json``, run until
SIGINT/SIGTERM or ``--duration-s``.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path
from typing import cast

from torsion.errors import ParameterError
from torsion.params import Motor
from torsion.rig import ad4
from torsion.rig.emulator.config import PORT_NAMES, EmulatorConfig
from torsion.rig.emulator.core import RigEmulator
from torsion.rig.errors import RigConfigError
from torsion.sched import ask_fifo


def build_parser() -> argparse.ArgumentParser:
    d = EmulatorConfig()
    p = argparse.ArgumentParser(prog="emulator", description=__doc__.split("\n\n")[0])
    p.add_argument("--params", default=d.params, help="parameter set name or YAML path (needs motor electrics)")
    p.add_argument("--drive-pole-rad-s", type=float, default=None,
                   help="drive lag pole in rad/s (the thesis found ~70); 0 = none; default: the parameter set's")
    p.add_argument("--supply-voltage", type=float, default=None, help="V at 100 %% duty; default: the parameter set's")
    p.add_argument("--encoder-baud", type=int, default=d.encoder_baud)
    p.add_argument("--drive-baud", type=int, default=d.drive_baud)
    p.add_argument("--encoder-turnaround-s", type=float, default=d.encoder_turnaround_s)
    p.add_argument("--drive-turnaround-s", type=float, default=d.drive_turnaround_s)
    p.add_argument("--node", type=int, default=d.node, help="MVP node address 1..63")
    p.add_argument("--motor-cpr", type=int, default=d.motor_cpr)
    p.add_argument("--load-cpr", type=int, default=d.load_cpr)
    p.add_argument("--gear-ratio", type=float, default=d.gear_ratio, help="motor encoder turns per actuator turn")
    p.add_argument("--initial-motor-count", type=int, default=d.initial_motor_count)
    p.add_argument("--initial-load-count", type=int, default=d.initial_load_count)
    p.add_argument("--byte3", choices=ad4.BYTE3_MODES, default=d.byte3)
    p.add_argument("--step-s", type=float, default=d.step_s, help="plant integration step, s")
    p.add_argument("--no-banner", action="store_true")
    p.add_argument("--no-strict-baud", action="store_true", help="accept any host baud")
    p.add_argument("--drop-rate", type=float, default=0.0)
    p.add_argument("--garbage-rate", type=float, default=0.0)
    p.add_argument("--stall-rate", type=float, default=0.0)
    p.add_argument("--stall-s", type=float, default=d.stall_s)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dir", default="",
                   help="folder for the port links and the control socket (default: a new temp dir)")
    p.add_argument("--ports-json", default="", help="write the port paths to this JSON file when ready")
    p.add_argument("--trace", default="", help="write a JSON line per drive request / fault to this file")
    p.add_argument("--duration-s", type=float, default=0.0, help="exit after this long (0 = until SIGINT/SIGTERM)")
    p.add_argument("--rt-priority", type=int, default=10,
                   help="SCHED_FIFO priority for the emulator (hardware does not wait for a CPU); 0 = normal "
                        "scheduling; falls back to normal scheduling when not permitted")
    return p


def _set_realtime(priority: int) -> str:
    """Real devices answer on time whatever the host's load: run the emulator at a real-time priority."""
    got, how = ask_fifo(priority, "--rt-priority 0")
    if got or priority <= 0:
        return how
    try:
        os.nice(-10)
        return f"{how}, nice -10"
    except OSError:
        return how


def config_from_args(a: argparse.Namespace) -> EmulatorConfig:
    return EmulatorConfig(
        params=a.params, drive_pole_rad_s=a.drive_pole_rad_s, supply_voltage=a.supply_voltage,
        encoder_baud=a.encoder_baud, drive_baud=a.drive_baud, encoder_turnaround_s=a.encoder_turnaround_s,
        drive_turnaround_s=a.drive_turnaround_s, node=a.node, motor_cpr=a.motor_cpr, load_cpr=a.load_cpr,
        gear_ratio=a.gear_ratio, initial_motor_count=a.initial_motor_count, initial_load_count=a.initial_load_count,
        byte3=a.byte3, step_s=a.step_s, banner=not a.no_banner, strict_baud=not a.no_strict_baud,
        drop_rate=a.drop_rate, garbage_rate=a.garbage_rate, stall_rate=a.stall_rate, stall_s=a.stall_s, seed=a.seed)


def main(argv: list[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    # Real-time first: sched_setscheduler(0, ...) sets the calling thread only, and a thread inherits
    # the policy of the thread that creates it. The trace writer is created with the emulator; at
    # normal priority it shares the GIL and the trace lock with the real-time device loop, which then
    # has to wait whenever the writer is preempted holding either (a priority inversion).
    sched = _set_realtime(a.rt_priority)
    try:
        emu = RigEmulator(config_from_args(a), Path(a.dir) if a.dir else None, Path(a.trace) if a.trace else None)
    except (RigConfigError, ParameterError) as err:
        print(f"[FATAL] emulator: {err}", file=sys.stderr, flush=True)
        return 2
    signal.signal(signal.SIGINT, emu.stop)
    signal.signal(signal.SIGTERM, emu.stop)
    info = emu.paths()
    pole = cast(Motor, emu.plant.model.params.motor).drive_pole_rad_s  # drive_params() requires a motor
    print(f"rig emulator ready: params {a.params}, drive pole {pole if pole else 'none'} rad/s, "
          f"encoders {a.encoder_baud} baud, drive {a.drive_baud} baud node {a.node}; {sched}", flush=True)
    for name in PORT_NAMES:
        print(f"  {name:14s} {info[name]} -> {info['devices'][name]}", flush=True)
    print(f"  {'control':14s} {info['control']}", flush=True)
    if a.ports_json:
        tmp = Path(a.ports_json + ".tmp")
        tmp.write_text(json.dumps(info, indent=1))
        os.replace(tmp, a.ports_json)
    try:
        emu.run(a.duration_s)
    finally:
        stats = {n: p.stats for n, p in emu.ports.items()}
        emu.close()
        print(f"rig emulator stopped after {emu.now_s():.3f} s: {json.dumps(stats)}", flush=True)
    return 0


__all__ = ["main", "build_parser", "config_from_args"]
