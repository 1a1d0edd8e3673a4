"""The dispatch the sweep and the study share, on a real local Ray: retries, failures, capacity, restarted actors."""

import os
import sys
import time

import pytest

from coevo.search import cluster
from coevo.search.dispatch import dispatch


@pytest.fixture(scope="module")
def ray_local():
    import ray
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # Ray's workers cannot import a test module
    cluster.start(None, num_cpus=2)
    yield ray
    cluster.stop()


def _flaky(key, marker_dir, fail_times):
    """Fails (by exception) its first ``fail_times`` attempts, then returns its key squared."""
    tries = sum(1 for f in os.listdir(marker_dir) if f.startswith(f"{key}-"))
    open(os.path.join(marker_dir, f"{key}-{tries}"), "w").close()
    if tries < fail_times:
        raise RuntimeError(f"attempt {tries} of {key} fails")
    return key * key


def test_failed_attempts_are_retried_then_recorded(ray_local, tmp_path):
    task = ray_local.remote(num_cpus=1, max_retries=0)(_flaky)
    events = []

    def submit(key, _slot, _attempt):
        return task.remote(key, str(tmp_path), {1: 1, 2: 5}.get(key, 0))

    got = dispatch([0, 1, 2], submit, attempts=3, on_event=events.append)
    assert not got.interrupted and set(got.outcomes) == {0, 1, 2}
    assert got.outcomes[0].ok and got.outcomes[0].result == 0 and got.outcomes[0].attempts == 1
    assert got.outcomes[1].ok and got.outcomes[1].result == 1 and got.outcomes[1].attempts == 2  # one retry
    assert not got.outcomes[2].ok and got.outcomes[2].attempts == 3 and "attempt 2 of 2 fails" in got.outcomes[2].error
    kinds = [(e.kind, e.key) for e in events]
    assert kinds.count(("retry", 2)) == 2 and kinds.count(("done", 2)) == 1 and kinds.count(("started", 1)) == 2


def _span(seconds):
    start = time.time()
    time.sleep(seconds)
    return start, time.time()


def test_tasks_run_within_the_capacity(ray_local):
    task = ray_local.remote(num_cpus=0, max_retries=0)(_span)  # Ray would run all at once: dispatch holds them
    got = dispatch(list(range(4)), lambda k, _s, _a: task.remote(0.3), attempts=1, capacity=lambda: 2,
                   cost=lambda k: 1)  # fmt: skip
    spans = sorted(o.result for o in got.outcomes.values())
    for t in (s for span in spans for s in span):
        assert sum(1 for a, b in spans if a <= t < b) <= 2  # never more than two at once
    big = dispatch([0], lambda k, _s, _a: task.remote(0.01), attempts=1, capacity=lambda: 1, cost=lambda k: 8)
    assert big.outcomes[0].ok  # a unit larger than the capacity still runs (alone)


class _Worker:
    def __init__(self, marker):
        self.marker = marker

    def work(self, key):
        if key == 1 and not os.path.exists(self.marker):
            open(self.marker, "w").close()
            os._exit(1)  # the actor's process dies mid-call
        return key + 100

    def pid(self):
        return os.getpid()


def test_a_slot_whose_actor_died_is_used_again_after_its_ping(ray_local, tmp_path):
    actor = ray_local.remote(num_cpus=0, max_restarts=-1, max_task_retries=0)(_Worker)
    workers = [actor.remote(str(tmp_path / "died"))]
    got = dispatch([0, 1, 2], lambda k, w, _a: w.work.remote(k), attempts=2, slots=workers,
                   ping=lambda w: w.pid.remote())  # fmt: skip
    assert {k: o.result for k, o in got.outcomes.items()} == {0: 100, 1: 101, 2: 102}
    assert got.outcomes[1].attempts == 2 and got.outcomes[2].attempts == 1
    with pytest.raises(ValueError, match="attempts"):
        dispatch([0], lambda k, w, _a: None, attempts=0)
