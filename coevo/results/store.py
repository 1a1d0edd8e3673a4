"""The results store: Parquet tables under a run folder, readable with plain pandas/pyarrow and validated on load.

A run folder is a local path or a pyarrow filesystem URI (``s3://bucket/prefix/run``; :mod:`coevo.location`).
Layout: ``<run>/<table>/part-NNNNN.parquet``, each file holding up to :data:`ROWS_PER_FILE` rows in order, so a
10 000-iteration run writes 10 files, not 10 000. Appending rewrites only the newest part, atomically: the rows go to a
dot-named temporary file that is then renamed over the part, or in one PUT on object storage (readers such as
``pyarrow.dataset`` and ``pandas.read_parquet`` ignore names starting with ``.``, and never see a half-written
part). Each file carries its table name and schema version in its Parquet metadata; :func:`load` checks both and the
columns, and names a corrupted or foreign file instead of skipping it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from coevo.errors import InputError
from coevo.location import Location
from coevo.sim.gait import METRICS as GAIT_METRICS
from coevo.sim.terrain import KINDS as TERRAIN_KINDS

ROWS_PER_FILE = 1000
_META_TABLE = b"coevo.table"
_META_VERSION = b"coevo.schema_version"

_TERMS = ("vel_reward", "done", "cyclic_hip", "ref_rot", "joint_angle_rew", "act_mag")

#: Every table begins with the run's identity and ends with its provenance.
_IDENTITY = [("experiment", pa.string()), ("run_id", pa.string()), ("method", pa.string()), ("terrain", pa.string()),
             ("seed", pa.int64())]  # fmt: skip
#: The CPU and numerical libraries the figures were computed with (:func:`coevo.rl.train.host_platform`; every
#: table from the versions below on).
_PLATFORM = [("platform", pa.string())]
_PROVENANCE = [("code_version", pa.string()), ("config_hash", pa.string()), *_PLATFORM]
_F, _I, _S, _LIST = pa.float64(), pa.int64(), pa.string(), pa.list_(pa.float64())
_GAIT = [(f"gait_{m}", _F) for m in GAIT_METRICS]
#: What a fine-tuned candidate's (or an entrant's final body's) evaluation measured, beside its return.
_OUTCOME = [("return_std", _F), ("length_mean", _F), ("fell_fraction", _F), ("diverged", _I), ("env_steps", _I),
            ("wall_s", _F)]  # fmt: skip
#: The mean return per terrain kind (NaN where none was met): training v4, candidates v3.
_PER_TERRAIN = [(f"return_{k}", _F) for k in TERRAIN_KINDS]
#: A final body's repeated fine-tunings (finals, version 4; one fine-tuning before it).
_FINETUNES = [("finetunes", _I), ("finetune_returns", _LIST), ("finetune_sd", _F)]
#: What a generation's fine-tuning and the update rule's check measured (generations, version 2).
_UPDATE = [("finetune_gain", _F), ("accepted", pa.bool_()), ("check_incumbent", _F), ("check_candidate", _F)]
#: ``sweep.audit_update``: the controller before the last update on a candidate's body (candidates, version 5), and
#: per generation the update's mean effect there and the env steps it took (generations, version 4).
_AUDIT_CANDIDATE = [("return_previous", _F)]
_AUDIT = [("update_effect", _F), ("audit_env_steps", _I)]


def _table(*columns: tuple[str, pa.DataType]) -> pa.Schema:
    return pa.schema([*_IDENTITY, *columns, *_PROVENANCE])


#: The tables coevo writes, by name: (schema version, Arrow schema). The README documents every column.
TABLES: dict[str, tuple[int, pa.Schema]] = {
    "training": (
        6,
        _table(
            ("iteration", _I),
            ("env_steps", _I),
            ("wall_s", _F),
            ("iteration_s", _F),
            ("step_s", _F),
            ("inference_s", _F),
            ("learn_s", _F),
            ("env_steps_per_s", _F),
            ("episodes", _I),
            ("return_mean", _F),
            ("return_std", _F),
            ("length_mean", _F),
            ("fell_fraction", _F),
            *[(f"term_{t}", _F) for t in _TERMS],
            ("diverged", _I),
            ("design_mean", _LIST),
            ("design_std", _LIST),
            ("design_clip_l1", _F),
            ("design_latent_clipped", _F),
            ("design_episodes", _I),
            ("loss_value", _F),
            ("loss_surrogate", _F),
            ("loss_entropy", _F),
            ("loss_design_surrogate", _F),
            ("loss_design_entropy", _F),
            ("learning_rate", _F),
            ("action_std", _F),
            ("action_clipped", _F),
            ("loss_symmetry", _F),
            *_PER_TERRAIN,
            ("assist", _F),
        ),  # fmt: skip
    ),
    "candidates": (
        5,
        _table(
            ("space", _S),
            ("generation", _I),
            ("candidate", _I),
            ("attempt", _I),
            ("status", _S),
            ("error", _S),
            ("z", _LIST),
            ("sigma", _LIST),
            ("nu", _LIST),
            ("kappa", _LIST),
            ("clip_l1", _F),
            ("fitness", _F),
            ("return_before", _F),
            *_AUDIT_CANDIDATE,
            *_OUTCOME,
            ("node", _S),
            ("worker", _I),
            *_GAIT,
            *_PER_TERRAIN,
        ),  # fmt: skip
    ),
    "evaluations": (
        5,
        _table(
            ("checkpoint", _S),
            ("iteration", _I),
            ("design", _S),
            ("simulator", _S),
            ("start", _S),
            ("policy", _S),
            ("episode", _I),
            ("episode_seed", _I),
            ("terrain_kind", _S),
            ("z", _LIST),
            ("return", _F),
            ("length", _F),
            ("fell", _F),
            ("diverged", _I),
            *_GAIT,
        ),  # fmt: skip
    ),
    "runs": (
        3,
        _table(
            ("group", _S),
            ("cell", _S),
            ("kind", _S),
            ("status", _S),
            ("attempts", _I),
            ("node", _S),
            ("wall_s", _F),
            ("env_steps", _I),
            ("budget", _I),
            ("final_return", _F),
            ("final_body_return", _F),
            ("folder", _S),
            ("error", _S),
        ),  # fmt: skip
    ),
    "finals": (
        6,
        _table(
            ("entrant", _S),
            ("source", _S),
            ("kind", _S),
            ("body", _S),
            ("controller", _S),
            ("space", _S),
            ("z", _LIST),
            ("sigma", _LIST),
            ("nu", _LIST),
            ("kappa", _LIST),
            ("finetune_iterations", _I),
            ("episodes", _I),
            ("eval_seed", _I),
            ("return_before", _F),
            ("return_mean", _F),
            *_FINETUNES,
            *_OUTCOME,
            *_GAIT,
            *_PER_TERRAIN,
        ),  # fmt: skip
    ),
    "generations": (
        4,
        _table(
            ("generation", _I),
            ("best_fitness", _F),
            ("mean_fitness", _F),
            ("median_fitness", _F),
            ("sigma", _F),
            ("mean_z", _LIST),
            ("evaluations", _I),
            ("failures", _I),
            ("env_steps", _I),
            ("wall_s", _F),
            ("update_rule", _S),
            *_UPDATE,
            *_AUDIT,
        ),  # fmt: skip
    ),
}

REWARD_TERMS = _TERMS

#: Columns each schema version added, by (table, version): older files are read with them as nulls (NaN).
ADDED: dict[tuple[str, int], list[tuple[str, pa.DataType]]] = {
    ("candidates", 2): _GAIT,
    ("training", 2): [("action_clipped", _F), ("loss_symmetry", _F)],
    ("training", 3): [("design_latent_clipped", _F)],
    ("generations", 2): _UPDATE,
    ("training", 4): _PER_TERRAIN,
    ("training", 5): [("assist", _F)],
    ("candidates", 3): _PER_TERRAIN,
    ("evaluations", 2): [("terrain_kind", _S)],
    ("evaluations", 3): [("start", _S)],
    ("evaluations", 4): [("policy", _S)],
    ("finals", 2): _PER_TERRAIN,
    ("finals", 3): [("eval_seed", _I)],
    ("finals", 4): _FINETUNES,
    ("finals", 5): [("body", _S)],
    ("runs", 2): [("final_body_return", _F)],
    ("training", 6): _PLATFORM,
    ("candidates", 4): _PLATFORM,
    ("evaluations", 5): _PLATFORM,
    ("runs", 3): _PLATFORM,
    ("finals", 6): _PLATFORM,
    ("generations", 3): _PLATFORM,
    ("candidates", 5): _AUDIT_CANDIDATE,
    ("generations", 4): _AUDIT,
}


class StoreError(InputError):
    """A results file is corrupted, foreign, or of another schema version."""


def _schema(table: str) -> tuple[int, pa.Schema]:
    if table not in TABLES:
        raise StoreError(f"unknown table {table!r}; coevo writes: {', '.join(TABLES)}")
    return TABLES[table]


class TableWriter:
    """Appends rows to one table of one run folder (see the module docstring for the layout)."""

    def __init__(self, run_dir: str | Path | Location, table: str) -> None:
        self.version, self.schema = _schema(table)
        self.table = table
        self.folder = Location.of(run_dir) / table
        self.folder.mkdir()
        parts = self.folder.files("part-*.parquet")
        self._part = len(parts) - 1 if parts else 0
        self._rows: list[dict[str, Any]] = []
        if parts:
            self._rows = _read_file(parts[-1], table).to_pylist()
            if len(self._rows) >= ROWS_PER_FILE:
                self._part, self._rows = self._part + 1, []

    def append(self, rows: Iterable[Mapping[str, Any]]) -> None:
        """Add rows (every schema column, nothing else) and rewrite the newest part atomically."""
        for row in rows:
            _check_row(self.table, self.schema, row)
            self._rows.append(dict(row))
            if len(self._rows) == ROWS_PER_FILE:
                self._write()
                self._part, self._rows = self._part + 1, []
        if self._rows:
            self._write()

    def truncate(self, column: str, keep_upto: int) -> int:
        """Drop rows whose ``column`` exceeds ``keep_upto`` (a resumed run redoes them); returns how many went."""
        dropped = 0
        for path in reversed(self.folder.files("part-*.parquet")):
            rows = _read_file(path, self.table).to_pylist()
            kept = [r for r in rows if r[column] <= keep_upto]
            dropped += len(rows) - len(kept)
            if len(kept) == len(rows):
                break
            if kept:
                _write_atomic(path, kept, self.schema, self.table, self.version)
            else:
                path.delete()
        parts = self.folder.files("part-*.parquet")
        self._part = len(parts) - 1 if parts else 0
        self._rows = _read_file(parts[-1], self.table).to_pylist() if parts else []
        if len(self._rows) >= ROWS_PER_FILE:
            self._part, self._rows = self._part + 1, []
        return dropped

    def _write(self) -> None:
        _write_atomic(self.folder / f"part-{self._part:05d}.parquet", self._rows, self.schema, self.table, self.version)


def write_part(run_dir: str | Path | Location, table: str, name: str, rows: list[Mapping[str, Any]]) -> Location:
    """Write ``rows`` as ``<run>/<table>/<name>.parquet`` atomically, replacing a file of that name.

    A fixed name per unit of work (``gen-00003`` for a sweep generation) makes a retried or resumed unit replace its
    rows instead of duplicating them.
    """
    version, schema = _schema(table)
    for row in rows:
        _check_row(table, schema, row)
    path = Location.of(run_dir) / table / f"{name}.parquet"
    _write_atomic(path, [dict(r) for r in rows], schema, table, version)
    return path


def _check_row(table: str, schema: pa.Schema, row: Mapping[str, Any]) -> None:
    names = set(schema.names)
    if set(row) != names:
        raise ValueError(f"{table} row: missing {sorted(names - set(row))}, unexpected {sorted(set(row) - names)}")


def _write_atomic(path: Location, rows: list[dict[str, Any]], schema: pa.Schema, table: str, version: int) -> None:
    meta = {_META_TABLE: table.encode(), _META_VERSION: str(version).encode()}
    arrow = pa.Table.from_pylist(rows, schema=schema.with_metadata(meta))
    sink = pa.BufferOutputStream()
    pq.write_table(arrow, sink)
    path.write_bytes(sink.getvalue().to_pybytes())


def _read_file(path: Location, table: str) -> pa.Table:
    version, schema = _schema(table)
    try:
        data = pq.read_table(pa.BufferReader(path.read_bytes()))
    except Exception as err:  # pyarrow raises several types for a damaged file
        raise StoreError(f"{path}: not a readable Parquet file ({err})") from None
    meta = data.schema.metadata or {}
    if meta.get(_META_TABLE) != table.encode():
        found = meta.get(_META_TABLE, b"none").decode()
        raise StoreError(f"{path}: not a coevo {table!r} table (its table tag is {found!r})")
    found = meta.get(_META_VERSION, b"none").decode()
    if found != str(version):
        older = found.isdigit() and 1 <= int(found) < version
        if not older:
            raise StoreError(f"{path}: {table} schema version {found}, this coevo reads versions 1 to {version}")
        for v in range(int(found) + 1, version + 1):  # an older file: the columns added since read as nulls
            for name, typ in ADDED.get((table, v), []):
                if name not in data.schema.names:
                    data = data.append_column(pa.field(name, typ), pa.nulls(len(data), typ))
    missing, extra = set(schema.names) - set(data.schema.names), set(data.schema.names) - set(schema.names)
    if missing or extra:
        raise StoreError(
            f"{path}: columns differ from the {table} schema version {version} "
            f"(missing {sorted(missing)}, unexpected {sorted(extra)})"
        )
    try:  # the schema's column order and types, whatever order a writer used
        return data.select(schema.names).cast(schema.with_metadata(data.schema.metadata))
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as err:
        raise StoreError(f"{path}: column types differ from the {table} schema version {version} ({err})") from None


def load(path: str | Path | Location, table: str) -> pd.DataFrame:
    """Every ``table`` row under ``path`` (a run folder, an experiment folder or a results root), validated.

    ``path`` may be a pyarrow filesystem URI (``s3://bucket/prefix``). Runs are concatenated in path order; an empty
    result is an error naming what was looked for.
    """
    _schema(table)
    root = Location.of(path)
    if not root.exists():
        raise StoreError(f"{root}: no such folder")
    files = root.files(f"{table}/*.parquet")
    if not files:
        raise StoreError(f"{root}: no {table!r} table found (expected <run>/{table}/*.parquet)")
    return pa.concat_tables([_read_file(f, table) for f in files]).to_pandas()
