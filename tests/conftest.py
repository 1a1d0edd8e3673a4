"""Shared fixtures: the real MyoLeg model and a small real basis. MyoSuite writes only into a temp dir of ours."""

import os
import signal
import sys
import tempfile
import time
from pathlib import Path

# A suite started in the background (`cmd &`, nohup) inherits SIGINT ignored, and so would the processes the Ctrl-C
# tests start: they would never see their Ctrl-C. A handled signal is reset to the default in a child at exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

_SCRATCH = Path(tempfile.mkdtemp(prefix="coevo-tests-"))
os.environ["COEVO_SCRATCH"] = str(_SCRATCH / "scratch")
os.environ["TMPDIR"] = str(_SCRATCH)
tempfile.tempdir = str(_SCRATCH)
os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("GIT_PYTHON_REFRESH", "quiet")
os.environ.setdefault("MUJOCO_GL", "disable")
# Every Ray port on 127.0.0.1 (Ray reads this when imported): tests send traffic to no other address.
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
# Ray's token file goes to the tests' folder, never the user's ~/.ray: one for the whole session (set before any
# fixture, module-scoped ones included, starts Ray), as Ray caches the token in the process.
os.environ["RAY_AUTH_TOKEN_PATH"] = str(_SCRATCH / "ray" / "auth_token")
os.environ.pop("RAY_ADDRESS", None)  # a user's cluster must not receive the tests' sweeps

import pytest  # noqa: E402

from coevo.morphology.spectral import BasisConfig, compute_basis  # noqa: E402
from coevo.sim.myoleg import load_model  # noqa: E402


@pytest.fixture(scope="session")
def scratch() -> Path:
    return _SCRATCH


@pytest.fixture
def model():
    """A fresh copy of the real MyoLeg model."""
    return load_model()


@pytest.fixture(scope="session")
def muscle_names():
    m = load_model()
    return [m.actuator(i).name for i in range(m.nu)]


@pytest.fixture(scope="session")
def small_basis():
    """A real symmetric basis on 2000 samples (a few seconds)."""
    return compute_basis(load_model(), BasisConfig(samples=2000, seed=3), "myolegs_with_torso.xml", progress=False)


@pytest.fixture(scope="session")
def small_basis_file(small_basis, tmp_path_factory):
    return small_basis.save(tmp_path_factory.mktemp("basis") / "basis.npz")


# One local Ray for the tests that sweep or study in this process (a module's `pytestmark = pytest.mark.shared_ray`):
# starting Ray costs ~10 s and each sweep or study used to start its own, and a study's tasks then start on warm
# workers instead of importing torch and MuJoCo again. A sweep or study that finds Ray connected leaves it running
# (as inside a study's task); a sweep kills its actors when it stops, a finished study has no tasks left. A test that
# needs Ray down in this process says `own_ray`: a cluster of its own, workers with another environment, or a study
# interrupted in-process, whose abandoned runs stop only with their Ray.
SHARED_RAY_CPUS = max(os.cpu_count() or 1, 2)  # what a tiny sweep's own local Ray had: max(cores, workers x cpus)


@pytest.fixture(scope="module", autouse=True)
def _shared_ray_for_the_modules_fixtures(request: pytest.FixtureRequest):
    # Autouse runs before a module's other module-scoped fixtures: one that sweeps finds the shared Ray up.
    if request.node.get_closest_marker("shared_ray") is not None:
        _start_shared_ray()
    yield


@pytest.fixture(autouse=True)
def _ray_as_the_test_needs(request: pytest.FixtureRequest):
    if request.node.get_closest_marker("own_ray") is not None:
        _stop_ray()
    elif request.node.get_closest_marker("shared_ray") is not None:
        _start_shared_ray()
        _every_cpu_free()
    yield


def _start_shared_ray() -> None:
    from coevo.search import cluster

    cluster.start(None, num_cpus=SHARED_RAY_CPUS)  # a no-op where Ray is up already


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # Within a module, the tests that need Ray down run after those that share it: the shared Ray then starts once
    # per module instead of once after each own_ray test (~9 s each). Modules keep their order, and so do the tests
    # of each kind, so module-scoped fixtures are still made once.
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        first.setdefault(item.nodeid.split("::")[0], i)

    def key(item: pytest.Item) -> tuple[int, bool]:
        own = item.get_closest_marker("own_ray") is not None and item.get_closest_marker("shared_ray") is not None
        return first[item.nodeid.split("::")[0]], own

    items.sort(key=key)


def _every_cpu_free(wait_s: float = 30.0) -> None:
    # A CPU still held when a test starts (by an actor or task an earlier test left) would hang its sweeps: named here
    # instead, and the shared Ray started afresh for the tests after.
    import ray

    total, deadline = ray.cluster_resources().get("CPU", 0), time.time() + wait_s
    while (free := ray.available_resources().get("CPU", 0)) < total and time.time() < deadline:
        time.sleep(0.2)
    if free < total:
        _stop_ray()
        pytest.fail(f"the shared Ray had {total - free:g} of its {total:g} CPUs still held when this test started")


def _stop_ray() -> None:
    if "ray" in sys.modules:  # a session that never used Ray need not import it
        from coevo.search import cluster

        cluster.stop()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    session.config.stash[_EXIT_STATUS] = int(exitstatus)
    _stop_ray()


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config: pytest.Config) -> None:
    # Leave without the interpreter's teardown once pytest has reported: one CI run (294 passed) then died of a
    # segmentation fault after the summary, while the interpreter tore down (where the native libraries' global
    # state goes: Ray's, torch's, MuJoCo's; no stack was recorded), which no test exercises and which turned a passing
    # suite into a failing `make test`. PYTHONFAULTHANDLER (the Makefile) dumps the threads of a crash in a test.
    if _EXIT_STATUS in config.stash and not os.environ.get("COEVO_TEST_FULL_TEARDOWN"):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(config.stash[_EXIT_STATUS])


_EXIT_STATUS = pytest.StashKey[int]()
