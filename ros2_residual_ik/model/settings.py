"""The solver's settings (``Settings``) and their names: what ``Solver(robot, **options)``
and a robot file's ``solver:`` map may set, with the defaults. The robot model reads the
names to refuse an unknown key of a robot file; what the values mean, and which are
valid, is the solver's (``solver.validate``)."""
from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class Settings:
    """Solver settings. The defaults are the paper's where it gives them (epsilon = 1e-10 on
    G at the default tolerance, DSTEP, DMAX); beta and xi are not printed in the paper."""

    tolerance: float = 1e-5           # position [m] and orientation [rad] error bound
    timeout: float = 0.005            # wall-clock budget [s], restarts included
    epsilon: float | None = None   # eq. 41 threshold on G; None: tolerance^2
    residual: str = "rotvec"          # rotvec (best measured) | xyz (eq. 7) | euler (eq. 5)
    #                                   | ypr (eq. 6)
    jacobian: str = "analytic"        # Appendix I | numeric | broyden (eqs. 12-14)
    jacobian_refresh: int = 10        # Broyden: recompute the true Jacobian every m iterations
    step_rule: str = "trust_region"   # Steps 3-6 | line_search (27-30) | levenberg_marquardt
    inverse: str = "auto"             # Step 2 Case 1 "generalized" | Case 2 "partitioned"
    objective: Any = None             # M1 | M2 | M3 | paper | manipulability | {name: w}
    #                                   | a Python callable f(q, q_start) (Case 1 only)
    limit_strategy: str = "shrink"    # Step 6 step reduction | clamp to the nearest limit
    mode: str = "speed"               # speed | distance | objective
    position_only: bool = False
    weights: tuple | None = None   # per-axis weights of r (x, y, z, rx, ry, rz), in the
    #                                   end-effector frame; 0 leaves that axis out
    tolerances: tuple | None = None  # per-axis bounds on |r_i| (end-effector frame)
    dstep: float = 1e-5               # smallest trust radius (eq. 40)
    dmax: float = 20.0                # largest trust radius
    beta: float = 0.5                 # radius / lambda reduction factor (eq. 40)
    xi: float = 20.0                  # local-minimum test (eq. 34)
    nu0: float = 1e-2                 # Levenberg-Marquardt nu(0) (Appendix II)
    nu_factor: float = 10.0           # Appendix II's xi > 1
    max_iterations: int = 100         # per attempt
    stall_window: int = 4             # an attempt that has not halved G in this many
    #                                   iterations stops as a local minimum (8 before:
    #                                   docs/solver.md, "Speed from any seed")
    restarts: bool = True             # restarts within the timeout
    restart_seeds: str = "table"      # table: the sampled poses nearest the target first
    #                                   (seeds.py), then random | random: random only
    max_restarts: int = -1            # -1: as many as the timeout allows
    random_seed: int | None = None
    seed_limit_tolerance: float = 1e-3  # seeds this close outside the limits are clipped
    history: bool = False
    avoid_collisions: bool = False    # reject solutions in collision (robot.collision)


SETTING_NAMES = {f.name for f in fields(Settings)}
