"""Compile-time settings of the numba kernels (one place; CI greps for hard-coded fastmath)."""

import os

# fastmath would reorder sums and make results depend on the thread count; elasticity needs
# 1e-10 reproducibility more than the last 10 % of speed.
FASTMATH = False
PARALLEL = True

# Threads of numba's OpenMP layer sleep between parallel regions instead of spinning (unless the user
# set OMP_WAIT_POLICY). A spinning thread competes with the main thread for the cores as soon as the
# machine has other work: an empty parallel region took 12-16 ms instead of 0.03 ms on the 2-core
# machine at load 9, and a path solve of the 16-cell strength example 1.9-2.9 times longer on two
# threads (BENCHMARKS.md, issue 20). Read when OpenMP starts, i.e. at the first parallel kernel.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
