"""``torsion live``: the live view beside a run, in its own process (the ``foxglove`` node).

Serves the run's topics (State, Command, Reference, SweepProgress, FrequencyPoint, JointState, /clock)
over the Foxglove WebSocket protocol on ``ws://HOST:PORT`` (127.0.0.1:8765 by default: this machine
only), and ``/bode``: the sweep's points so far against the predicted response (the one ``torsion bode
--law`` draws: ``--params``, ``--law``, ``--injection``, ``--period``). Open it in the Foxglove app
(open connection, the URL) with the layout in ``share/torsion_control/config/foxglove_layout.json``
(docs/live-view.md). This runs ``ros2 run torsion_control foxglove`` with these parameters; Ctrl-C
stops it (exit 0). Needs the workspace (``. scripts/env.sh``).
"""
from __future__ import annotations

import os
from argparse import REMAINDER, Namespace

from torsion.cli._common import Subparsers
from torsion.model import INPUTS
from torsion.sim.injection import INJECTIONS


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("live", help="live view of a run for the Foxglove app (WebSocket server, own process)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765, help="WebSocket port (default 8765; 0 = a free one, logged)")
    p.add_argument("--params", default="lofaro2008", help="plant parameter set of the prediction")
    p.add_argument("--law", default="", help="controller YAML or law name (re, smc, ...) of a closed-loop sweep")
    p.add_argument("--injection", default="plant_input", choices=list(INJECTIONS),
                   help="the analyzer's injection point (default plant_input)")
    p.add_argument("--input", default="torque", choices=INPUTS,
                   help="plant input of the prediction without a law (default torque)")
    p.add_argument("--period", type=float, default=1e-3, help="the run's control period, s (default 1e-3)")
    p.add_argument("ros_args", nargs=REMAINDER, help="after --: more node arguments (e.g. -p topics:=...)")
    p.set_defaults(func=run)


def command(args: Namespace) -> list[str]:
    from torsion.bench._proc import executable
    extra = [a for a in args.ros_args if a != "--"]
    params = {"host": args.host, "port": args.port, "params": args.params, "law": args.law,
              "injection": args.injection, "input": args.input, "control_period_s": args.period}
    ros = [x for k, v in params.items() for x in ("-p", f"{k}:={v if v != '' else chr(39) * 2}")]
    return [str(executable("torsion_control", "foxglove")), "--ros-args", *ros, *extra]


def run(args: Namespace) -> int:
    cmd = command(args)
    os.execv(cmd[0], cmd)
