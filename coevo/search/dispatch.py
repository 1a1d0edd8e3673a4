"""Units of work sent to Ray and every one brought back once: the sweep's candidates and the study's runs.

:func:`dispatch` takes the work's keys and a ``submit(key, slot, attempt)`` that starts one attempt and returns
its Ray future. Work runs either on *slots* (long-lived actors, one unit at a time each: the sweep's workers) or,
without slots, as Ray tasks up to a *capacity* (the study's runs, which Ray packs onto nodes by their CPUs).

Results are collected as they finish (``ray.wait``). An attempt that fails with a Ray error (the worker killed, its
node lost, an exception in the work) is retried until ``attempts`` tries, then recorded as failed with its error;
the other work goes on. A slot whose actor died is used again once it answers a ``ping`` (Ray restarts it). An actor
whose constructor raises would be restarted forever, so that stops everything with its error
(:class:`WorkerStartError`). On Ctrl-C the work in flight is either collected (short units: the sweep records its
candidates) or abandoned (long units that resume from their own checkpoints: the study's runs; Ray stops a
driver's tasks when the driver disconnects, and cancelling them here raced with their completion inside Ray
2.60, which then aborted the driver); either way :func:`dispatch` returns what it has, marked ``interrupted``.
"""

from __future__ import annotations

import dataclasses
import re
import time
from collections import deque
from collections.abc import Callable, Hashable, Sequence
from typing import Any, Literal

from coevo.errors import InputError


class WorkerStartError(InputError):
    """A worker raised in its constructor: the cluster cannot run coevo as configured (install, config)."""


@dataclasses.dataclass
class Outcome:
    """How one unit of work ended: its result, or the first line of its last error."""

    result: Any = None
    error: str = ""
    attempts: int = 0
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        """The work returned (its result may still say it diverged)."""
        return not self.error


@dataclasses.dataclass
class Event:
    """A change of state: ``started`` (an attempt began), ``retry`` (an attempt failed, another follows), ``done``."""

    kind: Literal["started", "retry", "done"]
    key: Hashable
    attempt: int
    slot: Any = None
    outcome: Outcome | None = None


@dataclasses.dataclass
class Dispatched:
    """Every finished key's outcome, and whether Ctrl-C stopped the dispatch early."""

    outcomes: dict[Hashable, Outcome]
    interrupted: bool = False


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _first_line(err: BaseException) -> str:
    """The error in one line: an exception raised in the work as its type and message, else Ray's own first line."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, BaseException):
        text = f"{type(cause).__name__}: {_ANSI.sub('', str(cause)).strip()}"
        if type(cause).__name__ not in ("RayError", "RayTaskError"):
            return text.splitlines()[0][:500]
    lines = [line.strip() for line in _ANSI.sub("", str(err)).splitlines() if line.strip()]
    return (lines[0] if lines else type(err).__name__)[:500]


def _check_started(err: BaseException, slot: Any, label: str) -> None:
    # Restarting a worker whose constructor raises would loop forever: stop and say why.
    if getattr(err, "actor_init_failed", False):
        lines = [line.strip() for line in str(err).splitlines() if line.strip()]
        raise WorkerStartError(f"{label} {slot} could not start: {lines[-1] if lines else err}") from None


def dispatch(
    keys: Sequence[Hashable],
    submit: Callable[[Hashable, Any, int], Any],
    attempts: int,
    *,
    slots: Sequence[Any] | None = None,
    ping: Callable[[Any], Any] | None = None,
    capacity: Callable[[], int] | None = None,
    cost: Callable[[Hashable], int] | None = None,
    on_event: Callable[[Event], None] | None = None,
    on_interrupt: Literal["collect", "abandon"] = "collect",
    label: str = "worker",
) -> Dispatched:
    """Run every key to an outcome (see the module docstring); keys start in the order given.

    ``slots``: the actors work runs on, one unit each at a time (``submit`` gets the slot; ``ping(slot)`` returns a
    future that answers once a restarted actor is back). Without slots, units run as tasks while the summed
    ``cost(key)`` of those in flight fits ``capacity()`` (read again whenever one finishes and every 10 s, so a
    growing cluster takes more); one unit always runs even if its cost exceeds the capacity. ``on_event`` hears
    every change; ``label`` names a slot in errors.
    """
    import ray
    from ray.exceptions import RayActorError, RayError

    if attempts < 1:
        raise ValueError(f"attempts must be >= 1, got {attempts}")
    say = on_event or (lambda _: None)
    pending = deque(keys)
    tries = dict.fromkeys(keys, 0)
    started: dict[Hashable, float] = {}
    outcomes: dict[Hashable, Outcome] = {}
    futures: dict[Any, tuple[Hashable | None, Any]] = {}  # future -> (key, slot); key None: a ping
    idle = list(reversed(range(len(slots)))) if slots is not None else []
    cost = cost or (lambda _: 1)
    in_flight = 0  # summed cost of the tasks running (slot-less mode)

    def start(key: Hashable, slot: Any) -> None:
        nonlocal in_flight
        tries[key] += 1
        started[key] = time.perf_counter()
        futures[submit(key, None if slots is None else slots[slot], tries[key])] = (key, slot)
        if slots is None:
            in_flight += cost(key)
        say(Event("started", key, tries[key], slot))

    def finish(key: Hashable, outcome: Outcome) -> None:
        outcome.attempts, outcome.wall_s = tries[key], time.perf_counter() - started[key]
        outcomes[key] = outcome
        say(Event("done", key, tries[key], outcome=outcome))

    def fill() -> None:
        if slots is not None:
            while pending and idle:
                start(pending.popleft(), idle.pop())
            return
        room = capacity() if capacity is not None else len(pending)
        while pending and (in_flight == 0 or in_flight + cost(pending[0]) <= room):
            start(pending.popleft(), None)

    try:
        fill()
        while futures:
            ready, _ = ray.wait(list(futures), num_returns=1, timeout=None if capacity is None else 10.0)
            if not ready:  # the capacity may have grown (nodes joined): read it again
                fill()
                continue
            key, slot = futures.pop(ready[0])
            if key is None:  # a restarted actor answers its ping: it takes work again
                try:
                    ray.get(ready[0])
                    idle.append(slot)
                except RayError as err:
                    _check_started(err, slot, label)
                    futures[ping(slots[slot])] = (None, slot)
                fill()
                continue
            if slots is None:
                in_flight -= cost(key)
            try:
                result = ray.get(ready[0])
            except RayError as err:
                _check_started(err, slot, label)
                if slots is not None:
                    if isinstance(err, RayActorError) and ping is not None:
                        futures[ping(slots[slot])] = (None, slot)  # Ray restarts it; use it when it answers
                    else:
                        idle.append(slot)
                if tries[key] < attempts:
                    say(Event("retry", key, tries[key], slot, Outcome(error=_first_line(err))))
                    pending.appendleft(key)
                else:
                    finish(key, Outcome(error=_first_line(err)))
            else:
                if slots is not None:
                    idle.append(slot)
                finish(key, Outcome(result=result))
            fill()
    except KeyboardInterrupt:
        for f, (key, _) in futures.items():
            if key is None or on_interrupt == "abandon":
                continue
            try:
                finish(key, Outcome(result=ray.get(f)))
            except RayError as err:
                finish(key, Outcome(error=_first_line(err)))
        return Dispatched(outcomes, interrupted=True)
    return Dispatched(outcomes)
