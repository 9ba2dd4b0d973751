"""Restart seeds from a coarse sampling of the workspace (beyond the paper).

A random restart starts from a random joint vector, whose tip is usually far from the
target; from there the iteration converges in well under half of the attempts on most
arms. ``SeedTable`` samples ``size`` joint vectors uniformly within the middle ``SPREAD``
of the limits, and ``size`` more within the whole range, once per robot, and keeps their
tip poses. Restarts start from the sampled configurations whose tip poses are nearest the
target, in the distance

    |p - p_t|^2 + ROTATION_WEIGHT * reach^2 * |R - R_t|_F^2

(``reach``: the largest tip distance from the base in the middle sample, so that both
terms are lengths squared): the middle sample's nearest and the whole range's nearest in
turn (``restart_order``), then random joint vectors. A solve without a seed, in speed mode,
starts from the nearest sample when mid-limits is ``SWAP_FACTOR`` times farther; a given
seed always goes first. docs/solver.md, "Speed from any seed", has the measurements
(bench/seed_profile.py).
"""
from __future__ import annotations

import threading
import weakref

import numpy as np
from numba import njit

from ..model import kinematics
from . import kernel_cache

#: Samples per robot: the nearest of 2048 converged on 82-93 % of first attempts on six
#: arms, of 1024 1-3 points less often, of 4096 0-4 points more often for twice the
#: search (``bench/seed_profile.py --tables``).
DEFAULT_SIZE = 2048
#: Weight of the rotation term (relative to reach^2); 0 (position only) converged less.
ROTATION_WEIGHT = 0.05
#: The samples are drawn from the middle ``SPREAD`` of each joint's range: the nearest
#: sample then sits off the limits more often (the whole range converged on 72-92 % of
#: first attempts; 0.6 was worse on puma560, whose targets near a limit need a start
#: near it).
SPREAD = 0.8
#: Nearest samples of each part (the middle ``SPREAD``, the whole range) tried as restarts,
#: the two parts in turn, before random restarts take over. The whole range's are for
#: targets that need a joint near a limit, which the middle's miss: on puma560 (base joint
#: within +-pi) 62 % of the targets that needed 6 or more attempts had the base joint in
#: the outer 10 % of its range, against 19 % of all targets. In turn with the middle's
#: four, they cut puma560's p99 from 184 to 84 iterations from mid-limit seeds, and from
#: 176 to 77 from random ones; panda's, ur5's and iiwa14's p99 fell or stayed (1000
#: targets each); the median did not change.
NEAREST = 4
#: Without a seed, in speed mode, mid-limits is left for the nearest sample when its tip
#: is more than this many times farther from the target (in the table's distance).
SWAP_FACTOR = 4.0
_RNG_SEED = 20260817  # the table is the same on every run


@njit(cache=True)
def _tip_poses(origins, tip, axes, types, qs, positions, rotations):
    n = qs.shape[1]
    J = np.empty((6, n))
    ws = kinematics.workspace(n)
    for k in range(qs.shape[0]):
        kinematics.fk_into(origins, tip, axes, types, qs[k], J, False, False, ws)
        for a in range(3):
            positions[k, a] = ws[0, 3, a]
            for b in range(3):
                rotations[k, 3 * a + b] = ws[0, a, b]


@njit(cache=True)
def pose_distance(p, R, pt, Rt, weight):
    """The table's distance between a pose (p, R) and the target (pt, Rt)."""
    d = 0.0
    for a in range(3):
        d += (p[a] - pt[a]) ** 2
    e = 0.0
    for a in range(3):
        for b in range(3):
            e += (R[a, b] - Rt[a, b]) ** 2
    return d + weight * e


@njit(cache=True)
def nearest(positions, rotations, pt, Rt, weight, out):
    """Indices of the ``out.shape[0]`` samples nearest the target, nearest first, into
    ``out``; returns the distance of the nearest."""
    k_max = out.shape[0]
    best = np.full(k_max, np.inf)
    for a in range(k_max):
        out[a] = -1
    for k in range(positions.shape[0]):
        d = (positions[k, 0] - pt[0]) ** 2 + (positions[k, 1] - pt[1]) ** 2 \
            + (positions[k, 2] - pt[2]) ** 2
        if d >= best[k_max - 1]:
            continue  # the rotation term only adds
        e = 0.0
        for a in range(3):
            for b in range(3):
                e += (rotations[k, 3 * a + b] - Rt[a, b]) ** 2
        d += weight * e
        if d >= best[k_max - 1]:
            continue
        j = k_max - 1
        while j > 0 and best[j - 1] > d:
            best[j] = best[j - 1]
            out[j] = out[j - 1]
            j -= 1
        best[j] = d
        out[j] = k
    return best[0]


@njit(cache=True)
def nearest_goes_first(positions, rotations, pt, Rt, weight, swap_factor, mid_p, mid_R,
                       out):
    """For a solve given no seed: searches the samples nearest the target into ``out``
    and says whether the nearest starts instead of mid-limits (whose tip, at ``mid_p``,
    ``mid_R``, is ``swap_factor`` times farther)."""
    d_near = nearest(positions, rotations, pt, Rt, weight, out)
    return out[0] >= 0 and pose_distance(mid_p, mid_R, pt, Rt, weight) > swap_factor * d_near


@njit(cache=True)
def restart_index(t, split, positions, rotations, pt, Rt, weight, near, near_wide,
                  searched):
    """The table row of the ``t``-th table restart (``restart_order``), or -1 when that
    nearest sample does not exist: even ``t`` the middle part's (rows below ``split``),
    odd ``t`` the whole range's (rows from ``split``). Each part is searched, into ``near``
    and ``near_wide``, when its first restart needs it; ``searched`` (two booleans) says
    which have been."""
    a = t // 2
    if t % 2 == 0:
        if not searched[0]:
            nearest(positions[:split], rotations[:split], pt, Rt, weight, near)
            searched[0] = True
        return near[a]
    if not searched[1]:
        nearest(positions[split:], rotations[split:], pt, Rt, weight, near_wide)
        searched[1] = True
    return split + near_wide[a] if near_wide[a] >= 0 else -1


class SeedTable:
    """``size`` joint vectors uniform within the middle ``spread`` of the robot's limits,
    then ``size`` within the whole range, and their tip poses. ``q``, ``positions`` and
    ``rotations`` are the middle part (views of the first ``size`` rows); ``all_q``,
    ``all_positions`` and ``all_rotations`` both parts, the whole range's from row
    ``split``."""

    def __init__(self, robot, size: int = DEFAULT_SIZE, spread: float = SPREAD) -> None:
        kernel_cache.ensure_checked()   # its kernels call kinematics'
        rng = np.random.default_rng(_RNG_SEED)
        lo = np.where(robot.limited, robot.lower, -np.pi)
        hi = np.where(robot.limited, robot.upper, np.pi)
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo) * spread
        middle = rng.uniform(c - h, c + h, size=(size, robot.n))
        whole = rng.uniform(lo, hi, size=(size, robot.n))
        self.split = size
        self.all_q = np.ascontiguousarray(np.vstack([middle, whole]))
        self.all_positions = np.empty((2 * size, 3))
        self.all_rotations = np.empty((2 * size, 9))
        _tip_poses(robot.origins, robot.tip, robot.axes, robot.types, self.all_q,
                   self.all_positions, self.all_rotations)
        self.q = self.all_q[:size]
        self.positions = self.all_positions[:size]
        self.rotations = self.all_rotations[:size]
        reach = float(np.max(np.linalg.norm(self.positions, axis=1))) if size else 1.0
        self.weight = ROTATION_WEIGHT * max(reach, 1e-3) ** 2
        self.swap_factor = SWAP_FACTOR
        self._mid = robot.mid.copy()
        T = robot.fk(self._mid)
        self.mid_position = np.ascontiguousarray(T[:3, 3])
        self.mid_rotation = np.ascontiguousarray(T[:3, :3])

    def nearest(self, Rt: np.ndarray, pt: np.ndarray, count: int = NEAREST) -> np.ndarray:
        """Indices of the ``count`` samples of the middle part whose tips are nearest the
        target."""
        out = np.empty(count, dtype=np.int64)
        nearest(self.positions, self.rotations, pt, Rt, self.weight, out)
        return out[out >= 0]

    def restart_order(self, Rt: np.ndarray, pt: np.ndarray) -> list:
        """Rows of ``all_q`` the restarts start from, in order: the ``NEAREST`` nearest
        samples of the middle part and of the whole range, in turn (``restart_index``)."""
        near = np.full(NEAREST, -1, dtype=np.int64)
        near_wide = np.full(NEAREST, -1, dtype=np.int64)
        searched = np.zeros(2, dtype=np.bool_)
        rows = [restart_index(t, self.split, self.all_positions, self.all_rotations, pt,
                              Rt, self.weight, near, near_wide, searched)
                for t in range(2 * NEAREST)]
        return [int(k) for k in rows if k >= 0]

    def start_without_seed(self, Rt: np.ndarray, pt: np.ndarray, starts) -> np.ndarray:
        """The first start of a solve given no seed: mid-limits, or the nearest sample when
        mid-limits' tip is ``swap_factor`` times farther from the target (mid-limits then
        goes next). Hands the restart order to ``starts`` (solver._Starts)."""
        out = np.empty(NEAREST, dtype=np.int64)
        first = nearest_goes_first(self.positions, self.rotations, pt, Rt, self.weight,
                                   self.swap_factor, self.mid_position, self.mid_rotation,
                                   out)
        order = self.restart_order(Rt, pt)
        if first:
            starts.queue.insert(0, self._mid.copy())
            starts.nearest = order[1:]
            return self.all_q[order[0]].copy()
        starts.nearest = order
        return self._mid.copy()


_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_TABLES_LOCK = threading.Lock()


def seed_table(robot) -> SeedTable:
    """The restart seeds of ``robot`` (a SeedTable of the default size), built on its first
    use (a few milliseconds) and kept while the robot lives and its attributes are not
    reassigned (``Robot.version``): it depends only on the chain and the limits. Built
    once, also when solver threads ask at the same time."""
    version = getattr(robot, "version", 0)
    with _TABLES_LOCK:
        kept = _TABLES.get(robot)
        if kept is None or kept[0] != version:
            kept = _TABLES[robot] = (version, SeedTable(robot))
    return kept[1]
