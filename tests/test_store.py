"""The Parquet results store: bounded files, atomic writes, validation on read."""

import math

import pandas as pd
import pytest

from coevo.results import store
from coevo.results.store import StoreError, TableWriter


def row(i):
    base = {name: 0.0 for name in store.TABLES["training"][1].names}
    base.update(
        run_id="r", experiment="e", method="sde", terrain="walk", seed=0, iteration=i, env_steps=10 * i,
        episodes=1, diverged=0, design_episodes=0, design_mean=[0.1, 0.2], design_std=[0.3, 0.3],
        code_version="x", config_hash="h", platform="p", return_mean=math.nan,
    )  # fmt: skip
    return base


def test_rows_go_to_a_bounded_number_of_files(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "ROWS_PER_FILE", 4)
    w = TableWriter(tmp_path, "training")
    for i in range(10):
        w.append([row(i)])
    files = sorted((tmp_path / "training").iterdir())
    assert [f.name for f in files] == ["part-00000.parquet", "part-00001.parquet", "part-00002.parquet"]
    assert store.load(tmp_path, "training")["iteration"].tolist() == list(range(10))
    # A writer opened later (a resumed run) continues the newest part.
    TableWriter(tmp_path, "training").append([row(10)])
    assert len(list((tmp_path / "training").iterdir())) == 3
    assert store.load(tmp_path, "training")["iteration"].tolist() == list(range(11))


def test_truncate_drops_rows_after_a_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "ROWS_PER_FILE", 4)
    w = TableWriter(tmp_path, "training")
    w.append([row(i) for i in range(10)])
    assert w.truncate("iteration", 5) == 4
    w.append([row(6)])
    assert store.load(tmp_path, "training")["iteration"].tolist() == list(range(7))


def test_a_row_with_missing_columns_is_refused(tmp_path):
    bad = row(0)
    del bad["wall_s"]
    with pytest.raises(ValueError, match="wall_s"):
        TableWriter(tmp_path, "training").append([bad])


def test_corrupted_foreign_and_missing_tables_are_named(tmp_path):
    TableWriter(tmp_path / "run", "training").append([row(0)])
    part = tmp_path / "run" / "training" / "part-00000.parquet"
    part.write_bytes(part.read_bytes()[:100])
    with pytest.raises(StoreError, match="part-00000.parquet: not a readable Parquet file"):
        store.load(tmp_path, "training")
    pd.DataFrame({"a": [1]}).to_parquet(part)
    with pytest.raises(StoreError, match="not a coevo 'training' table"):
        store.load(tmp_path / "run", "training")
    with pytest.raises(StoreError, match="no such folder"):
        store.load(tmp_path / "x", "training")
    (tmp_path / "empty").mkdir()
    with pytest.raises(StoreError, match="no 'training' table"):
        store.load(tmp_path / "empty", "training")
    with pytest.raises(StoreError, match="unknown table"):
        store.load(tmp_path, "nope")


def test_writes_leave_no_temporary_files(tmp_path):
    w = TableWriter(tmp_path, "training")
    for i in range(3):
        w.append([row(i)])
    assert [p.name for p in (tmp_path / "training").iterdir()] == ["part-00000.parquet"]


def test_a_table_of_another_column_type_is_named(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    TableWriter(tmp_path, "training").append([row(0)])
    part = tmp_path / "training" / "part-00000.parquet"
    data = pq.read_table(part)
    broken = data.set_column(data.schema.get_field_index("iteration"), "iteration", pa.array(["x"]))
    pq.write_table(broken.replace_schema_metadata(data.schema.metadata), part)
    with pytest.raises(StoreError, match="column types differ"):
        store.load(tmp_path, "training")


def test_an_older_schema_version_reads_with_the_added_columns_as_nan(tmp_path):
    # A candidates file of schema version 1 (before the gait columns), written as coevo 0.1 wrote it.
    import pyarrow as pa
    import pyarrow.parquet as pq

    version, schema = store.TABLES["candidates"]
    added = [name for v in range(2, version + 1) for name, _ in store.ADDED[("candidates", v)]]
    old = pa.schema([f for f in schema if f.name not in added])
    row = {f.name: ([0.0] if pa.types.is_list(f.type) else 0 if pa.types.is_integer(f.type) else
                    0.5 if pa.types.is_floating(f.type) else "x") for f in old}  # fmt: skip
    meta = {b"coevo.table": b"candidates", b"coevo.schema_version": b"1"}
    (tmp_path / "run" / "candidates").mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist([row], schema=old.with_metadata(meta)), tmp_path / "run/candidates/g.parquet")
    got = store.load(tmp_path / "run", "candidates")
    # v2 gait metrics, v3 per-terrain returns, v4 platform, v5 the audit's return_previous
    assert version == 5 and list(got.columns) == schema.names
    assert got[added].isna().all(axis=None) and got.fitness.tolist() == [0.5]
    # A newer version than this coevo knows is refused, naming both.
    meta[b"coevo.schema_version"] = b"9"
    pq.write_table(pa.Table.from_pylist([row], schema=old.with_metadata(meta)), tmp_path / "run/candidates/g.parquet")
    with pytest.raises(StoreError, match="schema version 9, this coevo reads versions 1 to 5"):
        store.load(tmp_path / "run", "candidates")
