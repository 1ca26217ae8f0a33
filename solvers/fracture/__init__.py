"""Event-driven (sequentially linear) quasi-static fracture of a periodic RVE.

Between two breaks the model is linear. For the current bond state the ``nr`` unit responses
(the ``nv`` unit Voigt strains, or the one path strain of a pure strain path) are solved once,
``K w_a = f_a`` (periodic fluctuation, warm-started from the previous event's responses), and give
the half elongations ``dl_a = A e_a + B w_a``, the bond gradients ``g_a = H dl_a`` and the secant
stiffness ``C_ab = dl_a . g_b / V``. The load path (:mod:`solvers.loading`) gives the strain
direction ``e_hat`` of the damaged RVE, so that at load ``lambda``

    e = lambda e_hat,   dl = lambda sum_a e_hat_a dl_a,   sigma = lambda C e_hat,
    U = 1/2 lambda^2 V e_hat . C e_hat.

One right-hand side per solve (``FractureSettings.rhs = 'path'``, the default with CG): a path
with stress constraints does not need ``C``, only the path state. Writing its strains
``e = lambda (e_G + Q^T beta)`` (``LoadPath.strain_basis``: ``G e = lambda g`` for every ``beta``),
the state at ``lambda = 1`` minimizes ``Pi(u, beta) = 1/2 dl . H dl - V q . beta`` with
``dl = B u + A e`` over the fluctuation and the free strain components; stationarity in ``beta`` is
``Q sigma = q``. ``Pi`` is a quadratic form whose Schur complement on ``beta`` is ``V Q C Q^T``
(positive definite while the RVE carries the path), solved by PCG on the bordered system
(``system.PathOperator``: the grain-AMG / FFT preconditioner on ``u``, ``(Q D Q^T)^-1`` with the affine
stiffness ``D = A^T H A`` on ``beta``), warm-started from the previous state. By linearity the
state at any ``lambda`` is ``lambda`` times it, so the critical load below stays exact. Stopping
rule of that CG: ``||r_u|| <= rtol max(||f_u||, f_scale)`` on the force rows (as for the unit
responses) and ``||r_beta|| <= rtol max(||f_beta||, ||Q D_0 Q^T||)`` on the stress-constraint rows
(``D_0`` of the intact RVE). It replaces the ``nv`` unit solves (6 right-hand sides in 3D) by one.
The unit responses are still solved at the start (the carry check and ``initial_stiffness``) and
whenever a round's path stress falls to ``stop_ratio`` times the peak or the path solve fails
(breakdown, or more than ``PATH_MAXITER_FACTOR * rebuild_factor`` times the base iterations): they
decide 'cut' against 'failed' exactly as without path solves. Not detected by path solves: a
singular ``[G; Q C]`` while the path stress is still carried (a crack parallel to a uniaxial load
cutting the box, which leaves the lateral strains undetermined but every bond ratio defined); the
run then goes on where the unit route stops with 'cut'.

With the bond measure per unit load ``mu_b`` (bond strain ``2 dl_b / L_b`` or force ``g_b / 2``,
:mod:`lattice.failure`) and the threshold ``t_b``, the ratio ``r_b = mu_b / t_b`` of every intact
bond in tension (``mu_b > 0``) fixes the next critical load exactly:

    lambda_c = 1 / max_b r_b.

Bonds whose measure is below ``ZERO_TENSION`` (1e-9) times the largest one count as unloaded
(round-off of an exact zero). One *event* is: scale the load to ``lambda_c`` (the critical state,
a peak of the saw-tooth),
break every bond with ``r_b >= (1 - tie_tol) max r`` (bonds that tie with the most critical one,
e.g. a whole direction group of a homogeneous lattice, break together, in bond order), re-solve at
the same macroscopic state (``lambda`` fixed, so the strain-controlled part of the path stays and
the stress-controlled part keeps its value) and break every bond whose ratio at ``lambda_c`` now
reaches ``1 - tie_tol``; repeat (an *avalanche*, one solve per round) until none does (the relaxed
state). Each round costs one batched solve. The energy released in an event is

    D = U_critical - U_relaxed + V lambda_c q . beta      (external work of the stress constraints,
                                                           zero for every path with q = 0)

and along the ray between events no energy is dissipated (the secant path of a linear body), so
the dissipated energy is the sum of the events' ``D`` and ``W_ext = U + D`` (tested).

Clusters cut loose by a crack (``lattice.state.connectivity(...).floating``) carry no load at any
macroscopic strain: their exact equilibrium is a rigid motion with zero energy. They are taken out
of the mechanics (their particles fixed, their bonds dropped from the energy, not counted as broken
and never breaking) and counted in ``n_floating``.

Stopping: complete failure ('failed') when the relaxed path stress falls to ``stop_ratio`` times
the peak (a crack that cuts the box normal to a uniaxial stress opens at zero stress under the
axial-strain control of ``uniaxial_stress``); 'cut' when the path system ``[G; Q C]`` becomes
singular (only a purely stress-controlled ``mixed`` path can lose it). Singular means that the
smallest singular value of its stress block ``P C P^T`` is below ``1 / SINGULAR_COND`` (1e-12) times
the larger of its largest one and the affine stiffness of the intact RVE on that block
(``LoadPath.direction``): a dimensionless test, so that a material in Pa, GPa or any other unit,
stiff or nearly incompressible, gives the same run. 'no-tension' when no intact bond is in tension
(the path breaks nothing more, e.g. pure compression); 'limit' at ``max_events`` / ``max_load`` /
``max_seconds``.

Checkpoints (:func:`run` with ``checkpoint``, :func:`save_checkpoint`) hold the bond state, the
responses, the preconditioner's build mask, the counters and the event records, with the problem's
fingerprint and the settings that change the result (``FractureProblem.checkpoint_settings``); a
resume refuses a checkpoint of another problem or other settings and a damaged file, naming what
differs. A run stopped at a limit resumes under the current limits and then runs exactly as a run
that was never stopped (the same curve and broken bonds, tested).

Linear solver per round (measured in BENCHMARKS.md and benchmarks/results/strength_perf.md):
sparse direct (``splu``, a new factorization per round, the unit responses) for 2D models up to
``solvers.fracture.settings.DIRECT_MAX_DOF`` (1,200) DOFs, else PCG (path solves, above) warm-started from the
previous state with the grain-AMG preconditioner (built on the current damage; a solve that needs
more than ``rebuild_factor`` times the fewest iterations a solve with it needed is repeated with a
new one, and one that needs more than half of that keeps its result and has the next solve
build anew: ``solvers.preconditioners.PreconditionerCache``; 'fft', the reference medium, never
needs a rebuild but needs five times more iterations).
The CG stopping rule of the unit responses is ``||f - K w|| <= rtol max(||f||, f_scale)`` with
``f_scale`` the undamaged affine force norm, i.e. an absolute accuracy fixed for the whole run
(default rtol 1e-10). The break sequence is tested to be the same with PCG at ``rtol`` 1e-8 and
1e-10, with one or ``nv`` right-hand sides and with the direct solver.

Outside the solves, what depends on the bond state is carried from one state to the next
(:mod:`solvers.fracture.caches`): the clusters are searched again only when a newly broken bond's
ends lose their last two-bond detour, the unit affine forces of the bordered system are updated at
the broken bonds' neighbourhood (equal bit for bit to a full evaluation), and the bond ratios of a
solution are computed once.
"""

from __future__ import annotations

from .checkpoints import CheckpointError, load_checkpoint, save_checkpoint
from .driver import run, strength
from .events import FractureState, init, step
from .problem import FractureProblem
from .results import FractureResult, result
from .settings import STATUSES, FractureSettings
from .system import Solution

__all__ = ["FractureSettings", "FractureProblem", "FractureState", "Solution", "FractureResult", "init", "step", "run",
           "result", "strength", "save_checkpoint", "load_checkpoint", "CheckpointError", "STATUSES"]
