"""Running a campaign on Dask distributed: one task per case, results in ``DIR/results.parquet``.

``run_campaign`` expands the spec into cases, keys each by the hash of its flight
(:func:`sitl.jobs.campaign.spec.case_id`), skips with ``resume`` the cases already in the results without
an error, and submits the others to a Dask cluster: a ``LocalCluster`` of ``workers`` single-threaded
worker processes by default, or the scheduler at ``scheduler`` (``tcp://HOST:PORT``, e.g. one started with
``dask scheduler`` and ``dask worker``). A task lost with its worker (killed, crashed) is re-run by the
scheduler on another worker (Dask's ``allowed-failures``, default 3), and each task has ``retries`` on
top of that, so no case is lost. Rows are judged against the spec's criteria on the client and written
to ``results.parquet`` (atomically: temporary file, then rename) as they arrive, so an interrupted
campaign keeps what it flew and ``--resume`` picks up from there. Each task flies its case on the spec's
engine (``[engine] kind``, or ``engine``): the two processes of ``mba fly``, or both in the worker's
process over the same wire (:mod:`sitl.jobs.inprocess`).

The case folders must be reachable by the workers at the same path (a shared file system on a real
cluster; the workers write the run folders, the client writes the results and the report).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
from pathlib import Path

from autopilot.interface.atomic import atomic_write

from .case import run_case
from .spec import CampaignSpec, SpecError, case_id, check_engine, expand_cases, load_spec, materialise

RESULTS = "results.parquet"


def judge(row: dict, spec: CampaignSpec) -> dict:
    """``row`` with ``pass_<metric>`` per criterion and ``passed`` (no error, every criterion met; the
    criterion ``departed eq false`` is judged on the row's own ``departed``). Values are made what a
    parquet column holds (lists as JSON text, non-finite numbers None), so fresh and resumed rows agree."""
    out = {k: _plain(v) for k, v in row.items()}
    ok = row.get("error") is None
    for c in spec.criteria:
        p = c.passes(out.get(c.metric))
        out[f"pass_{c.metric}"] = p
        ok = ok and p
    out["passed"] = bool(ok)
    return out


def read_results(out_dir) -> list[dict]:
    """The rows of ``DIR/results.parquet`` (empty if there is none)."""
    import pyarrow.parquet as pq

    path = Path(out_dir) / RESULTS
    return pq.read_table(path).to_pylist() if path.is_file() else []


def write_results(out_dir, rows: list[dict]) -> Path:
    """``DIR/results.parquet`` from ``rows`` (columns: the union of the rows' keys; missing values null)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, None] = {}
    for r in rows:
        cols.update(dict.fromkeys(r))
    table = pa.Table.from_pylist([{k: _plain(r.get(k)) for k in cols} for r in rows])
    path = Path(out_dir) / RESULTS
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def _plain(v):
    """A value parquet can hold in one typed column: lists (e.g. aircraft = [2]) as their JSON text."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _client(workers: int | None, scheduler: str | None):
    from distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="30s"), None
    cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1, processes=True,
                           dashboard_address=None, host="127.0.0.1")
    return Client(cluster), cluster


@contextlib.contextmanager
def dask_mapper(workers: int | None = None, scheduler: str | None = None):
    """A ``map``-like function (ordered results) on a Dask cluster: the scheduler at ``scheduler``, a
    LocalCluster of ``workers`` processes, or, with neither, the builtin ``map`` (no cluster)."""
    if not workers and not scheduler:
        yield map
        return
    client, cluster = _client(workers, scheduler)
    try:
        yield lambda fn, *its: client.gather(client.map(fn, *its, pure=False))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def plan(spec: CampaignSpec, out_dir: Path) -> list[dict]:
    """Every case of the spec with its id, folder and flight: ``{"id", "dir", "factors", "flight"}``."""
    out = []
    for case in expand_cases(spec):
        flight = materialise(spec, case["factors"])
        cid = case_id(spec, flight)
        out.append({"id": cid, "dir": str(out_dir / "cases" / cid), "factors": case["factors"], "flight": flight})
    return out


def run_campaign(spec_path, out_dir=None, *, workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, retries: int = 2, engine: str | None = None, progress: bool = True,
                 log=print) -> dict:
    """Fly every case of the spec (see the module docstring); returns the campaign summary (also in
    ``DIR/campaign.json``), with the report written by :func:`sitl.jobs.campaign.report.write_report`.
    ``engine``: 'processes' or 'inprocess', instead of the spec's ``[engine] kind``."""
    from tqdm import tqdm
    from distributed import as_completed

    from .report import write_report

    spec = load_spec(spec_path)
    if engine is not None:
        try:
            check_engine(spec, engine)
        except SpecError as exc:
            raise SpecError(f"{spec.source}: --engine {engine}: {exc}") from None
        spec.engine = engine
    out_dir = Path(out_dir or Path("runs") / f"campaign-{Path(spec_path).stem}-{time.strftime('%Y%m%d-%H%M%S')}").resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(spec_path, out_dir / "spec.toml")
    cases = plan(spec, out_dir)
    ids = [c["id"] for c in cases]
    if len(set(ids)) != len(ids):
        log(f"mba campaign: {len(ids) - len(set(ids))} case(s) identical to another (same flight): flown once")
    done = {r["case_id"]: r for r in read_results(out_dir)} if resume else {}
    if not resume and (out_dir / RESULTS).is_file():
        (out_dir / RESULTS).unlink()
    kept = {k: v for k, v in done.items() if v.get("error") is None and k in set(ids)}
    todo = list({c["id"]: c for c in cases if c["id"] not in kept}.values())
    settings = {"report": spec.report, "metrics": spec.metrics, "keep_logs": False, "engine": spec.engine}
    rows = {k: judge(v, spec) for k, v in kept.items()}
    log(f"mba campaign: {spec.name}: {len(cases)} cases, {len(kept)} already done, {len(todo)} to fly "
        f"({spec.engine} engine); "
        f"results in {out_dir / RESULTS}")
    t0 = time.monotonic()
    failed = 0
    if todo:
        client, cluster = _client(workers, scheduler)
        try:
            log(f"mba campaign: Dask scheduler {client.scheduler.address}, "
                f"{len(client.scheduler_info().get('workers', {}))} worker(s)")
            futures = [client.submit(run_case, c["dir"], spec.airframe, c["id"], c["factors"], c["flight"], settings,
                                     key=f"case-{c['id']}", retries=retries, pure=False) for c in todo]
            bar = tqdm(total=len(todo), unit="flight", disable=not progress, dynamic_ncols=True)
            last_write = 0.0
            for fut in as_completed(futures):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - the task failed beyond its retries
                    cid = fut.key.removeprefix("case-")
                    row = {"case_id": cid, **next(c["factors"] for c in todo if c["id"] == cid),
                           "error": f"task failed: {type(exc).__name__}: {exc}"}
                row = judge(row, spec)
                rows[row["case_id"]] = row
                failed += not row["passed"]
                bar.update(1)
                bar.set_postfix(failed=failed)
                if time.monotonic() - last_write > 5.0:
                    write_results(out_dir, list(rows.values()))
                    last_write = time.monotonic()
            bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    ordered = [rows[i] for i in dict.fromkeys(ids) if i in rows]
    write_results(out_dir, ordered)
    summary = {"name": spec.name, "spec": str(out_dir / "spec.toml"), "out_dir": str(out_dir), "cases": len(ordered),
               "flown": len(todo), "skipped": len(kept), "passed": sum(r["passed"] for r in ordered),
               "failed": sum(not r["passed"] for r in ordered), "errors": sum(r.get("error") is not None for r in ordered),
               "departed": sum(bool(r.get("departed")) for r in ordered), "wall_s": time.monotonic() - t0,
               "results": str(out_dir / RESULTS)}
    summary["report"] = str(write_report(out_dir, spec, ordered))
    with atomic_write(out_dir / "campaign.json", "w") as fh:
        json.dump(summary, fh, indent=1)
    return summary
