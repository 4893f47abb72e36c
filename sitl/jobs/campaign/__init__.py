"""``mba campaign``: many nonlinear flights on a Dask cluster, with probabilities in the report.

``mba campaign SPEC.toml [--workers N | --scheduler tcp://HOST:PORT] [--out DIR] [--resume] [--engine E] [--json]``
reads the spec (:mod:`.spec`: a scenario template, factors as grids or random draws, metrics and pass
criteria), flies every case as one Dask task on the full two-process lockstep stack, or with
``--engine inprocess`` on the same flight code in one process (:mod:`.case`, :mod:`.engine`,
:mod:`sitl.jobs.inprocess`), writes one row per flight to ``DIR/results.parquet`` and the report ``DIR/report.md``
(:mod:`.report`). ``mba fly --case DIR/cases/CASE_ID`` re-flies one case with its full report.
"""

from .engine import judge, plan, read_results, run_campaign, write_results
from .spec import CampaignSpec, SpecError, case_id, expand_cases, load_spec, materialise, toml_dumps

__all__ = ["CampaignSpec", "SpecError", "case_id", "expand_cases", "judge", "load_spec", "materialise", "plan",
           "read_results", "run_campaign", "toml_dumps", "write_results"]
