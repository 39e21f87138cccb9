"""Run a checked sweep run (torsion.runs.spec) through the nodes, recording its bag.

Composed (default): one ``torsion_ros`` container process with ``recorder analyzer [<law>_controller]
plant`` (or ``driver`` for the rig and its emulator) in data-flow order, one params file with a
section per node; ``separate``: each node its own process over DDS, started in the order that loses
nothing (the recorder, the analyzer once the recorder listens, the controller, the plant once they
are up; the rig: the driver first). The emulator (plant kind ``emulator``) is a process of its own
on pseudo-terminals. The run's folder gets the bag (``metadata.yaml`` + ``<name>_0.mcap``), the
analyzer's ``analyzer.json``, ``params.yaml`` (every node's section), the controller's
``controller.yaml``, the run's recipe ``recipe.json`` (torsion.runs.recipe: what the recorder stores
in the bag, so that ``torsion sweep --replay BAG`` runs it again) and the logs; until the run has
succeeded they are kept in a staging folder beside it, so a failed run leaves the folder as it was.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import yaml

from torsion.errors import TorsionError
from torsion.runs import recipe
from torsion.runs.spec import RunSpec

#: topics every run records
TOPICS = ",".join(f"{t}:torsion_msgs/msg/{m}" for t, m in (
    ("state", "State"), ("command", "Command"), ("excitation", "Excitation"), ("reference", "Reference"),
    ("frequency_point", "FrequencyPoint"), ("frequency_response", "FrequencyResponse"),
    ("sweep_progress", "SweepProgress"), ("controller_status", "ControllerStatus")))
#: files that say a folder holds a run
RUN_MARKERS = ("metadata.yaml", "analyzer.json", "bode.json", "report.md")
#: what a progress line is, in the nodes' output: the analyzer's point lines, a warning, a fault
PROGRESS_RE = re.compile(r"\[analyzer\].*(settling|refining|measuring|sweep (complete|aborted))|\[WARN\]|FATAL|ERROR")
_PREFIX_RE = re.compile(r"^\[[A-Z]+\] \[[0-9.]+\] \[analyzer\]: ")


class RunError(TorsionError):
    """A run that gave no result: which part stopped and its last words."""


def check_out(out: Path, replace: bool) -> None:
    """The run's folder must not hold a run (``replace``: it is removed first) nor anything else."""
    if out.exists() and not out.is_dir():
        raise RunError(f"output folder {out} is a file")
    if not out.exists():
        return
    held = [m for m in RUN_MARKERS if (out / m).exists()] + [p.name for p in out.glob("*.mcap")]
    if held and not replace:
        raise RunError(f"output folder {out} holds a run ({', '.join(held[:3])}): give another --out, or "
                       f"--replace to replace it")
    if held:
        shutil.rmtree(out)
    elif any(out.iterdir()):
        raise RunError(f"output folder {out} is not empty and holds no run: give another --out")
    else:
        out.rmdir()


def sections(spec: RunSpec, out: Path, logs: Path, *, separate: bool) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """(the nodes in data-flow order, one params section per node)."""
    sim = spec.plant_kind == "sim"
    an: dict[str, Any] = {"result_file": str(logs / "analyzer.json"), "wait_subscribers": 1,
                          "start_delay_s": 1.0 if separate else 0.2, "control_period_s": spec.period_s}
    if spec.params is not None:
        an["params"] = spec.params
    if spec.injection != "reference":
        an["input"] = spec.input
    an.update(spec.sweep)
    sec: dict[str, dict[str, Any]] = {"recorder": {"bag": str(out), "topics": TOPICS}, "analyzer": an}
    nodes = ["recorder", "analyzer"]
    if spec.controller_node is not None:
        ctl = dict(spec.controller)
        if spec.injection == "reference":
            ctl["reference_lockstep"] = True
        sec[spec.controller_node] = ctl
        nodes.append(spec.controller_node)
    if sim:
        sec["plant"] = {"joint_states_every": 0, "wait_for_subscribers": len(nodes), "params": spec.params,
                        "input": spec.input, "control_period_s": spec.period_s, "mode": "lockstep",
                        **spec.plant_set}
        nodes.append("plant")
    else:
        nodes.append("driver")
    return nodes, sec


def _executable(package: str, name: str) -> str:
    from torsion.bench._proc import executable
    return str(executable(package, name))


EXECUTABLES = {"recorder": ("torsion_control", "recorder"), "analyzer": ("torsion_control", "analyzer"),
               "plant": ("torsion_plant", "plant"), "driver": ("torsion_rig_driver", "driver")}


class _Part:
    """One process of the run, its output into ``log`` (and its progress lines to ``say``)."""

    def __init__(self, name: str, cmd: list[str], log: Path, env: dict[str, str], say: Callable[[str], None] | None,
                 pass_fds: tuple[int, ...] = ()) -> None:
        self.name, self.log = name, log
        self._fh: IO[str] = open(log, "w")
        self.popen: subprocess.Popen[str] = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, start_new_session=True,
            env=env, pass_fds=pass_fds, errors="replace")
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._pump, args=(say,), daemon=True)
        self._thread.start()

    def _pump(self, say: Callable[[str], None] | None) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self._fh.write(line)
            self._fh.flush()
            self.lines.append(line)
            if say is not None and PROGRESS_RE.search(line):
                say(_PREFIX_RE.sub("", line.rstrip("\n")))

    def text(self) -> str:
        return "".join(self.lines)

    def stop(self) -> int | None:
        from torsion.bench._proc import stop_group
        code = stop_group(self.popen, timeout=30.0)  # type: ignore[arg-type]   # a recorder closes its bag (seen > 15 s at load 19)
        self._thread.join(5.0)
        self._fh.close()
        return code


def _wait_for(cond: Callable[[], bool], timeout: float, part: _Part | None = None) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        if part is not None and part.popen.poll() is not None:
            return False
        time.sleep(0.1)
    return cond()


EMULATED_PARAMS = "emulated_params.yaml"


def emulated_params(spec: RunSpec, logs: Path) -> str:
    """The parameter set the emulator runs: the run's, or with the run file's drive pole and delay written
    to ``logs/emulated_params.yaml`` (moved into the run's folder at its end: the set the measured loop
    is compared with; the comparison read the named set without the pole before)."""
    if spec.drive_pole_rad_s is None and spec.delay_s is None:
        return str(spec.params)
    import dataclasses

    from torsion import params as params_mod
    p = params_mod.load(str(spec.params))
    if p.motor is not None and spec.drive_pole_rad_s is not None:
        p = p.with_motor(dataclasses.replace(p.motor, drive_pole_rad_s=spec.drive_pole_rad_s or None))
    if spec.delay_s is not None:
        p = dataclasses.replace(p, delay_s=spec.delay_s)
    f = logs / EMULATED_PARAMS
    f.write_text(yaml.safe_dump(params_mod.to_mapping(p), sort_keys=False))
    return str(f)


def _emulator(spec: RunSpec, logs: Path, env: dict[str, str]) -> tuple[_Part, tuple[str, str, str]]:
    import json
    ports_json = logs / "ports.json"
    cmd = [_executable("torsion_rig_driver", "emulator"), "--dir", str(logs / "ports"), "--ports-json",
           str(ports_json), "--trace", str(logs / "drive_trace.jsonl"), "--params", emulated_params(spec, logs),
           "--encoder-baud", str(spec.encoder_baud), "--drive-baud", str(spec.drive_baud)]
    for k, v in spec.emulator_faults.items():           # plant.faults: the emulator's random link faults
        cmd += [f"--{k.replace('_', '-')}", str(v)]
    emu = _Part("emulator", cmd, logs / "emulator.log", env, None)
    if not _wait_for(ports_json.is_file, 30.0, emu):
        emu.stop()
        raise RunError(f"the rig emulator did not start: {emu.text().strip()[-300:] or 'no output'}")
    j = json.loads(ports_json.read_text())
    return emu, (j["motor_encoder"], j["load_encoder"], j["drive"])


def run(spec: RunSpec, out: Path, *, separate: bool = False, env: dict[str, str] | None = None,
        say: Callable[[str], None] = print, pass_fds: tuple[int, ...] = ()) -> dict[str, Any]:
    """Run ``spec`` into ``out`` (which :func:`check_out` has cleared); returns {"wall_s", "exit_code"}.
    Raises :class:`RunError` when the run gave no bag or no analyzer result."""
    env = {**os.environ, **(env or {})}
    out = out.resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    logs = out.parent / f".{out.name}.run-{os.getpid()}"
    if logs.exists():
        shutil.rmtree(logs)
    logs.mkdir()
    nodes, sec = sections(spec, out, logs, separate=separate)
    files: list[str] = []
    parts: list[_Part] = []
    t0 = time.monotonic()
    code: int | None = None
    try:
        if spec.plant_kind != "sim":
            if spec.plant_kind == "emulator":
                emu, ports = _emulator(spec, logs, env)
                parts.append(emu)
                say(f"emulator up ({Path(str(spec.params)).name}, drive pole "
                    f"{'of the set' if spec.drive_pole_rad_s is None else f'{spec.drive_pole_rad_s:g} rad/s'}, "
                    f"delay {'of the set' if spec.delay_s is None else f'{spec.delay_s:g} s'}): "
                    + " ".join(ports))
            else:
                assert spec.ports is not None
                ports = spec.ports
            from torsion.runs.spec import shipped_driver_config
            files += ["--params-file", str(shipped_driver_config())]
            sec["rig_driver"] = {"motor_port": ports[0], "load_port": ports[1], "drive_port": ports[2],
                                 "encoder_baud": spec.encoder_baud, "drive_baud": spec.drive_baud,
                                 "period_s": spec.period_s, **spec.driver}
        # the run, in its bag (torsion sweep --replay BAG runs it again); its nodes' sections as params.yaml has them
        sec["recorder"]["recipe_file"] = str(logs / recipe.RECIPE_FILE)
        emulated = logs / EMULATED_PARAMS
        recipe.write(recipe.build(spec, sec, emulated=str(emulated) if emulated.is_file() else None,
                                  separate=separate), logs / recipe.RECIPE_FILE)
        if spec.controller_node is not None:
            (logs / "controller.yaml").write_text(yaml.safe_dump(
                {spec.controller_node: {"ros__parameters": sec[spec.controller_node]}}, sort_keys=False))
        pf = logs / "params.yaml"
        pf.write_text(yaml.safe_dump({n: {"ros__parameters": p} for n, p in sec.items()}, sort_keys=False))
        files += ["--params-file", str(pf)]
        remap = ([f"{spec.controller_node}:command:=command_raw"] if spec.injection == "controller_output"
                 and spec.controller_node else [])
        wall = spec.max_wall_s or None
        if not separate:
            cmd = [_executable("torsion_ros", "container"), *nodes, "--until", "any", "--ros-args", *files]
            for r in remap:
                cmd += ["-r", r]
            main = _Part("container", cmd, logs / "container.log", env, say, pass_fds)
            parts.append(main)
        else:
            main = _separate(spec, nodes, files, remap, logs, env, say, pass_fds, parts)
        try:
            code = main.popen.wait(wall)
        except subprocess.TimeoutExpired:
            say(f"the sweep did not finish within max_wall_s {spec.max_wall_s:g} s: stopped")
            code = None
    finally:
        for p in reversed(parts):
            p.stop()
    wall_s = time.monotonic() - t0
    result = logs / "analyzer.json"
    if code is None or not (out / "metadata.yaml").is_file() or not result.is_file():
        last = [ln.strip() for p in parts for ln in p.lines if "FATAL" in ln or "ERROR" in ln]
        tail = last[-1] if last else next((p.text().strip().splitlines()[-1] for p in reversed(parts)
                                           if p.text().strip()), "no output")
        raise RunError(f"run {spec.name} failed (exit {code}): {tail[:300]}; logs in {logs}")
    for f in logs.iterdir():
        if f.name != "ports":
            shutil.move(str(f), out / f.name)
    shutil.rmtree(logs, ignore_errors=True)
    return {"wall_s": wall_s, "exit_code": code}


def _separate(spec: RunSpec, nodes: list[str], files: list[str], remap: list[str], logs: Path, env: dict[str, str],
              say: Callable[[str], None], pass_fds: tuple[int, ...], parts: list[_Part]) -> _Part:
    """Each node its own process; returns the analyzer's."""
    def start(node: str) -> _Part:
        pkg, exe = EXECUTABLES.get(node, ("torsion_control", node))
        cmd = [_executable(pkg, exe), "--ros-args", *files]
        if node == spec.controller_node:
            for r in remap:
                cmd += ["-r", r.split(":", 1)[1]]
        log = "controller" if node == spec.controller_node else node
        p = _Part(node, cmd, logs / f"{log}.log", env, say if node in ("analyzer", "plant", "driver") else None,
                  pass_fds)
        parts.append(p)
        return p
    if "driver" in nodes:
        start("driver")
    start("recorder")
    time.sleep(1.5)
    an = start("analyzer")
    _wait_for(lambda: "base grid" in an.text() or "sweeps" in an.text(), 20.0, an)
    if spec.controller_node is not None:
        c = start(spec.controller_node)
        _wait_for(lambda: "reference_lockstep" in c.text(), 10.0, c)
        time.sleep(0.5)
    if "plant" in nodes:
        start("plant")
    return an


__all__ = ["RUN_MARKERS", "RunError", "TOPICS", "check_out", "run", "sections"]
