"""The ``gcs`` command line (:mod:`groundstation.cli.main` dispatches to one module per command).

Importing this package, which the ``gcs`` script does before numpy is loaded, turns off numpy's
transparent-huge-page advice for large arrays (``NUMPY_MADVISE_HUGEPAGE=0`` unless the user set it):
with the common kernel setting ``transparent_hugepage/defrag = madvise`` the first touch of every
large array may stall in memory compaction, measured at 0.3-0.6 s per 50 MB array on a long-running
machine, several times what the arrays' work costs (docs/learning.md, "Speed").
"""

import os

os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
