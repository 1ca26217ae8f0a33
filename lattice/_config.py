"""Compile-time settings of the numba kernels (one place; CI greps for hard-coded fastmath)."""


# fastmath would reorder sums and make results depend on the thread count; elasticity needs
# 1e-10 reproducibility more than the last 10 % of speed.
FASTMATH = False
PARALLEL = True


# OMP_WAIT_POLICY is left to the user (OpenMP's default: spin a while, then sleep). Measured on the
# 2-core machine (BENCHMARKS.md, issue 20, fourth part): PASSIVE (threads sleep at once) made the
# 16-cell strength path solve 3 times faster at load 9, where spinning threads fight other work for
# the cores, but the same on an idle machine, and explicit dynamics on bcc 1.3-1.5 times slower on
# an idle machine. On a shared, busy machine set OMP_WAIT_POLICY=PASSIVE before starting Python.
