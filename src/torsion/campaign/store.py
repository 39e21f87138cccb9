"""Results that survive: one Parquet file per finished member, written as it finishes.

    DIR/campaign.json        the spec's digest, the plan (members, columns) and one entry per run
    DIR/spec.yaml            the spec as given
    DIR/parts/m<member>.parquet   one row each: written to a temporary name, flushed and renamed,
                             so a kill at any moment leaves whole files only
    DIR/results.parquet      every row, sorted by member (rewritten at the end of each run)

``--resume`` reads the parts, checks the spec is the same (digest) and runs only the members
that have no part: nothing finished is lost or computed twice.
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from torsion.errors import TorsionError


class StoreError(TorsionError, RuntimeError):
    """The output folder cannot hold (or continue) this campaign."""


class Store:
    def __init__(self, out: str | Path, schema: pa.Schema) -> None:
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.schema = schema

    # --- set-up -------------------------------------------------------------------------
    def open(self, digest: str, spec_text: str, plan: dict[str, Any], resume: bool) -> int:
        """Prepare the folder; returns this run's number (1 for a new campaign)."""
        meta_path = self.out / "campaign.json"
        if meta_path.exists():
            meta = json.loads(meta_path.read_text())
            if not resume:
                raise StoreError(f"{self.out} already holds a campaign ({len(self.done())} members finished): "
                                 "--resume to continue it, or choose another --out")
            if meta.get("digest") != digest:
                raise StoreError(f"{self.out} holds a campaign of another spec (digest {meta.get('digest')}, this "
                                 f"spec {digest}): choose another --out")
            was = bool(meta.get("plan", {}).get("through_nodes", False))
            if was != bool(plan.get("through_nodes", False)):
                raise StoreError(f"{self.out} holds a campaign run {'with' if was else 'without'} --through-nodes: "
                                 f"resume it the same way, or choose another --out")
        else:
            if self.out.exists() and any(self.out.iterdir()):
                raise StoreError(f"{self.out} is not empty and holds no campaign: choose another --out")
            meta = {"digest": digest, "plan": plan, "runs": []}
        self.parts.mkdir(parents=True, exist_ok=True)
        (self.out / "spec.yaml").write_text(spec_text)
        meta["runs"].append({"started_unix_s": time.time()})
        self._write_meta(meta)
        return len(meta["runs"])

    def _write_meta(self, meta: dict[str, Any]) -> None:
        tmp = self.out / ".campaign.json.tmp"
        tmp.write_text(json.dumps(meta, indent=2))
        os.replace(tmp, self.out / "campaign.json")

    def finish_run(self, **info: Any) -> None:
        meta = json.loads((self.out / "campaign.json").read_text())
        meta["runs"][-1].update(info)
        self._write_meta(meta)

    # --- rows ---------------------------------------------------------------------------
    def done(self) -> set[int]:
        if not self.parts.is_dir():
            return set()
        return {int(f.name[1:-8]) for f in self.parts.glob("m*.parquet")}

    def write(self, row: dict[str, Any]) -> None:
        table = pa.Table.from_pylist([row], schema=self.schema)
        name = f"m{int(row['member']):07d}.parquet"
        tmp = self.parts / f".{name}.tmp"
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.parts / name)

    def table(self) -> pa.Table:
        files = sorted(self.parts.glob("m*.parquet"))
        if not files:
            return self.schema.empty_table()
        t = pa.concat_tables([pq.read_table(f, schema=self.schema) for f in files])
        return t.sort_by("member")

    def consolidate(self) -> pa.Table:
        t = self.table()
        tmp = self.out / ".results.parquet.tmp"
        pq.write_table(t, tmp)
        os.replace(tmp, self.out / "results.parquet")
        return t
