"""The inverse kinematics of Section IV-D on a ``model.Robot``: the residuals (eqs. 4-7),
the compiled iteration and its step rules (steps, eqs. 27-40), the redundant Case 2
(redundancy, eqs. 18-26) with the objectives of eqs. 45-48, restart seeds (seeds), the
one-call speed mode (speed_mode), and ``Solver`` / ``solve`` around them, with the clock
the kernels read and the guard of numba's cache (kernel_cache); paper is Section V's
example. It imports ``model`` and ``errors``, never ``motion`` or ``ros``."""
from .objectives import Objective, make_objective
from .seeds import SeedTable, seed_table
from .solver import MODES, IKResult, Solver, Status, check_seed, solve, warmup

__all__ = ["Solver", "solve", "warmup", "IKResult", "Status", "MODES", "check_seed",
           "make_objective", "Objective", "SeedTable", "seed_table"]
