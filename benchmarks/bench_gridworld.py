"""Grid World benchmark (ICRA 2013 Fig. 3): BNIRL and Abbeel IRL with value iteration and RTDP.

Same code and options as ``gcs bench gridworld`` (:func:`bnirl.gridworld.fig3.main`);
prints one JSON object on stdout (``--json`` is implied), progress on stderr::

    python benchmarks/bench_gridworld.py --sizes 100,1000,10000,100000,1000000 --repeats 5 \\
        --plot benchmarks/fig3.png
"""

from __future__ import annotations

import sys

from bnirl.gridworld.fig3 import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--json" not in argv:
        argv.append("--json")
    sys.exit(main(argv))
