"""Results of a campaign: runs.parquet (one row per run), summary.md and plots."""
from __future__ import annotations

from pathlib import Path


def write_parquet(path: Path, rows: list):
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.Table.from_pylist(rows)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)


def write_results(out: Path, meta: dict, spec, rows_by_id: dict) -> list:
    rows = [rows_by_id[i] for i in sorted(rows_by_id)]
    p = out / "runs.parquet"
    write_parquet(p, rows)
    return [p]
