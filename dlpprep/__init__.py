"""dlpprep: porous TPMS scaffolds sliced directly into DLP printer jobs."""

import os as _os

# dlpprep parallelises over layers with processes; a multi-threaded BLAS inside each worker
# oversubscribes the cores (a full-HD layer's U@V product: 2.5 ms on one thread, 40 ms with two
# threads per process on a loaded 2-core machine, measured). The user's own setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"
