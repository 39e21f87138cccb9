"""Sweep runs: a run file (``spec``) and the nodes it runs (``execute``), for ``torsion sweep``."""
from torsion.runs.spec import RunFileError, RunSpec, build_run, load_run

__all__ = ["RunFileError", "RunSpec", "build_run", "load_run"]
