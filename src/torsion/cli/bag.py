"""``torsion bag info BAG [--json]`` and ``torsion bag repair BAG [--json]``.

``info`` (like ``ros2 bag info``), JSON keys:
  path, version, storage_identifier, ros_distro   the bag and its metadata.yaml (None for a lone .mcap)
  files          each: path, size_bytes, chunks, compression, message_count
  topics         each: name, type, count, type_hash, serialization_format, offered_qos_profiles
  message_count  messages in the MCAP summaries (metadata_message_count: what metadata.yaml says)
  start_ns, end_ns, duration_s, size_bytes, custom_data

``repair`` rebuilds the summary of every MCAP file whose writer died (the
partial last chunk is dropped) and metadata.yaml from the chunks, like
``ros2 bag reindex``; a complete bag whose metadata.yaml matches its files is
left as it is (one line says so). A ``.reserve`` a killed writer left is
removed. JSON keys: bag, files (each path, was_complete, problem, messages,
bytes_dropped), message_count, complete, metadata_written, metadata_problem,
reserve_removed.
"""
from __future__ import annotations

from argparse import Namespace

from torsion.cli._common import Subparsers, dump_json


def add_parser(sub: Subparsers) -> None:
    p = sub.add_parser("bag", help="rosbag2 MCAP bags: info, repair")
    bs = p.add_subparsers(dest="bag_command", metavar="COMMAND")
    bs.required = True
    pi = bs.add_parser("info", help="topics, types, counts, duration of a bag folder or .mcap")
    pi.add_argument("bag", help="bag folder (with metadata.yaml) or a lone .mcap file")
    pi.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    pi.set_defaults(func=run_info)
    pr = bs.add_parser("repair", help="rebuild summary and metadata.yaml of a bag whose recorder was killed")
    pr.add_argument("bag", help="bag folder or a lone .mcap file")
    pr.add_argument("--json", action="store_true", help="print JSON (keys in the module docstring)")
    pr.set_defaults(func=run_repair)


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return str(n)


def run_info(args: Namespace) -> int:
    from torsion.bag import info

    res = info(args.bag)
    if args.json:
        print(dump_json(res))
        return 0
    print(f"Files:             {', '.join(f['path'] for f in res['files'])}")
    print(f"Bag size:          {_size(res['size_bytes'])}")
    print(f"Storage id:        {res['storage_identifier']}  (metadata version {res['version']}, "
          f"ros_distro {res['ros_distro']})")
    print(f"Duration:          {res['duration_s']:.9f} s")
    print(f"Start:             {res['start_ns']} ns")
    print(f"End:               {res['end_ns']} ns")
    print(f"Messages:          {res['message_count']}")
    print(f"Chunks:            {sum(f['chunks'] for f in res['files'])} "
          f"({', '.join(sorted({c for f in res['files'] for c in f['compression']}))})")
    width = max((len(t["name"]) for t in res["topics"]), default=0)
    for i, t in enumerate(res["topics"]):
        head = "Topic information: " if i == 0 else "                   "
        print(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']} | Count: {t['count']} | "
              f"Serialization Format: {t['serialization_format']}")
    return 0


def run_repair(args: Namespace) -> int:
    from torsion.bag import repair

    res = repair(args.bag)
    if args.json:
        print(dump_json(res))
        return 0
    reserve = "; removed the .reserve file a killed writer left" if res["reserve_removed"] else ""
    if res["complete"]:
        n = len(res["files"])
        what = "the file" if n == 1 else f"{n} files"
        what += " and metadata.yaml" if res["bag"] != res["files"][0]["path"] else ""
        print(f"{res['bag']}: complete, {what} left as is: {res['message_count']} messages{reserve}")
        return 0
    for f in res["files"]:
        state = "complete" if f["was_complete"] else \
            f"repaired ({f['problem']}; {f['bytes_dropped']} bytes dropped)"
        print(f"{f['path']}: {state}; {f['messages']} messages")
    if res["metadata_written"]:
        print(f"metadata.yaml rebuilt ({res['metadata_problem']}): {res['message_count']} messages{reserve}")
    elif reserve:
        print(reserve[2:].capitalize())
    return 0
