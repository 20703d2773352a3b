"""What the sweep tests share (tests/sweeps and tests/reliability): writing a sweep file, a free port, and a
two-worker LocalCluster with the code version pinned."""

import contextlib
import logging
import os
import socket

import yaml

FIXTURES_MODULE = "vsdrake_sweep_fixtures"


def write(tmp_path, name, data):
    """``data`` as the sweep file ``tmp_path/name.yaml``."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def local_cluster(*, allowed_failures: int | None = None, silence=logging.ERROR):
    """A Client of a two-worker LocalCluster, the code version pinned for client and workers alike (the tree may
    be edited while the tests run, and a worker the nanny restarts would otherwise, rightly, refuse the tasks)
    and the sweep fixtures' module allowed as a python target."""
    import dask
    from distributed import Client, LocalCluster

    from vsdrake.sweeps.spec import ALLOW_PYTHON_ENV
    from vsdrake.sweeps.version import ENV_OVERRIDE, hashed_version

    saved = {k: os.environ.get(k) for k in (ENV_OVERRIDE, ALLOW_PYTHON_ENV)}
    os.environ[ENV_OVERRIDE] = f"{hashed_version()}-pinned"
    os.environ[ALLOW_PYTHON_ENV] = FIXTURES_MODULE
    settings = {} if allowed_failures is None else {"distributed.scheduler.allowed-failures": allowed_failures}
    with dask.config.set(settings):
        cluster = LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=silence,
        )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
