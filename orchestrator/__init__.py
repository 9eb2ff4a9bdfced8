"""Co-simulation master, CLI, results, metrics and plots (the CLI's ``rendezvous`` command).

Importing the package sets one BLAS thread (:data:`BLAS_ENV`) in this process's environment, before
numpy is first imported by any of its modules, and so in every process it starts (campaign workers,
the CSV writer): every matrix here is small (6 x 6 to 12 x 12), and OpenBLAS's worker threads only
contend for the cores (on a loaded 2-core machine the docking run was 5x slower with them). A value
already in the environment wins.
"""

import os as _os

#: The BLAS environment of every process of a run.
BLAS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
for _var, _val in BLAS_ENV.items():
    _os.environ.setdefault(_var, _val)
