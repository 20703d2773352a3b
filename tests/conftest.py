"""What every test process shares: one BLAS thread per pytest-xdist worker.

README command (2) runs the suite in one xdist worker per core (``-n 2``). OpenBLAS starts one thread per core in
each process, so two workers ran four busy-waiting BLAS threads on two cores, and the BLAS-heavy tests took about
twice as long as with one thread per worker (two concurrent runs of tests/vision/test_noise_estimation.py: 44.5 s
against 21.3 s, measured on the 2-core host). A worker therefore uses one thread per library unless the
environment sets another count; the processes the tests start (scenario runs, notebook kernels, Dask workers)
inherit it. A run without xdist keeps the libraries' defaults.

This runs before any test module imports numpy (this file is the first conftest a worker loads).
"""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_var, "1")
