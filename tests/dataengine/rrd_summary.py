"""Read an .rrd back with rerun's own reader: entity -> archetype columns and temporal row count."""

from __future__ import annotations

from collections import defaultdict

from rerun.chunk import RrdReader


def summarise(path) -> dict[str, dict]:
    out: dict[str, dict] = defaultdict(lambda: {"columns": set(), "rows": 0, "static": set()})
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entry = out[str(chunk.entity_path).lstrip("/")]
        names = {n for n in chunk.to_record_batch().schema.names if ":" in n}
        if chunk.is_static:
            entry["static"] |= names
        else:
            entry["columns"] |= names
            entry["rows"] += chunk.num_rows
    return dict(out)


def chunk_column(path, entity: str, column: str) -> list:
    """Every value of one column of one entity, in chunk order (pyarrow -> Python)."""
    values = []
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if str(chunk.entity_path).lstrip("/") == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names:
                values += batch.column(column).to_pylist()
    return values
