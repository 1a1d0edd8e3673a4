"""Results: the Parquet store (:func:`load` reads any table of a run, an experiment or a results root) and figures."""

from coevo.results.store import load

__all__ = ["load"]
