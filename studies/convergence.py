"""Richardson extrapolation from successive resolutions: ``solvers.convergence`` (re-exported here for studies)."""

from solvers.convergence import observed_order, richardson

__all__ = ["richardson", "observed_order"]
