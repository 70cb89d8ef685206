"""The sweep command's Dask executor: an address that is no scheduler, TLS without its
configuration and a scheduler without workers are refused within the connect timeout."""

import socket
import threading
import time

import pytest

import lmi_ptc.tolerances
from lmi_ptc.cli import _open_executor
from lmi_ptc.exceptions import ExecutorError

pytest.importorskip("distributed")
SECONDS = 2.0


@pytest.fixture(autouse=True)
def short_timeout(monkeypatch):
    monkeypatch.setattr(lmi_ptc.tolerances, "DASK_CONNECT_SECONDS", SECONDS)


@pytest.fixture
def silent_server():
    """A TCP port that accepts connections and never answers (hung over 100 s before)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    accepted = []
    threading.Thread(target=lambda: [accepted.append(srv.accept()) for _ in range(8)],
                     daemon=True).start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    srv.close()


def _refused(address, match):
    t0 = time.monotonic()
    with pytest.raises(ExecutorError, match=match):
        _open_executor("dask", address, "--executor")
    return time.monotonic() - t0


def test_an_address_that_is_no_scheduler_is_refused_in_time(silent_server):
    assert _refused(silent_server, "accepts connections but does not answer as a Dask "
                                   "scheduler") < SECONDS + 5


def test_tls_without_its_configuration_is_an_executor_error():
    _refused("tls://127.0.0.1:1", "cannot connect to the Dask scheduler at tls://")


@pytest.mark.slow
def test_a_scheduler_without_workers_is_refused_and_one_with_a_worker_is_used():
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as empty:
        assert _refused(empty.scheduler_address, "has no worker") < SECONDS + 5
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        client = _open_executor("dask", cluster.scheduler_address, "--executor")
        try:
            assert client.submit(lambda: 41 + 1).result(timeout=30) == 42
        finally:
            client.close()
