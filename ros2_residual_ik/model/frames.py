"""A tf2-style frame buffer without ROS: a tree of stamped parent -> child transforms,
interpolated in time, as tf2's BufferCore keeps them.

Each frame has one parent. A dynamic link keeps the transforms of the last ``cache_time``
seconds (tf2's default is 10 s); a static link keeps one, valid at every time. A lookup
walks both frames up to their common ancestor and composes the links, each at the
requested time: between two stamped samples the translation is interpolated linearly and
the rotation by slerp, as tf2 does. A time of None means the latest time at which every
dynamic link on the path has data (tf2's ``Time(0)``). A time outside a link's samples is
an extrapolation, allowed up to ``tolerance`` seconds, where the nearest sample is used.

Times are seconds in whatever clock the stamps use (ROS time, or simulation time).
"""
from __future__ import annotations

import bisect
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import IKError
from .transforms import normalize_quaternion, quaternion_to_matrix, slerp

MAX_DEPTH = 1000   # tf2's MAX_GRAPH_DEPTH: a longer chain is a loop in the data


class FrameTransformError(IKError):
    """No transform between two frames. ``source`` and ``target`` name them."""

    reason = "no transform"

    def __init__(self, target: str, source: str, detail: str):
        super().__init__(f"no transform from {source!r} to {target!r}: "
                         f"{self.reason}: {detail}")
        self.target, self.source, self.detail = target, source, detail


class UnknownFrameError(FrameTransformError):
    """A frame that no transform names."""

    reason = "unknown frame"


class DisconnectedFramesError(FrameTransformError):
    """Both frames are known, but in two separate trees."""

    reason = "frames not connected"


class ExtrapolationError(FrameTransformError):
    """The requested time lies outside the buffered transforms of a link (by more than
    the tolerance)."""

    reason = "extrapolation"


@dataclass
class _Link:
    """The transforms of one child frame in its parent frame, oldest first."""

    parent: str
    static: bool
    stamps: list = field(default_factory=list)
    translations: list = field(default_factory=list)
    rotations: list = field(default_factory=list)     # unit quaternions (x, y, z, w)

    def insert(self, stamp: float, xyz: np.ndarray, quat: np.ndarray,
               cache_time: float) -> None:
        if self.static:
            self.stamps, self.translations, self.rotations = [stamp], [xyz], [quat]
            return
        k = bisect.bisect_right(self.stamps, stamp)
        if k > 0 and self.stamps[k - 1] == stamp:       # a repeated stamp replaces
            self.translations[k - 1], self.rotations[k - 1] = xyz, quat
            return
        self.stamps.insert(k, stamp)
        self.translations.insert(k, xyz)
        self.rotations.insert(k, quat)
        cut = bisect.bisect_left(self.stamps, self.stamps[-1] - cache_time)
        if cut:
            del self.stamps[:cut], self.translations[:cut], self.rotations[:cut]

    def at(self, t: float, tolerance: float) -> np.ndarray | None:
        """The 4x4 parent <- child at time t; None when t is outside the samples by more
        than ``tolerance``."""
        if self.static:
            return _matrix(self.translations[0], self.rotations[0])
        first, last = self.stamps[0], self.stamps[-1]
        if t <= first:
            return _matrix(self.translations[0], self.rotations[0]) \
                if first - t <= tolerance else None
        if t >= last:
            return _matrix(self.translations[-1], self.rotations[-1]) \
                if t - last <= tolerance else None
        k = bisect.bisect_right(self.stamps, t)
        t0, t1 = self.stamps[k - 1], self.stamps[k]
        u = (t - t0) / (t1 - t0)
        xyz = (1.0 - u) * self.translations[k - 1] + u * self.translations[k]   # lerp
        quat = slerp(self.rotations[k - 1], self.rotations[k], u)
        return _matrix(xyz, quat)


def _matrix(xyz: np.ndarray, quat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = quaternion_to_matrix(quat)
    T[:3, 3] = xyz
    return T


def _inverse(T: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = T[:3, :3].T
    inv[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return inv


def _clean(frame: str) -> str:
    return frame.lstrip("/")        # tf2 strips a leading slash too


class FrameBuffer:
    """Stamped transforms between named frames, looked up as tf2's Buffer does.

    Thread-safe: transforms may be added from one thread while others look them up.
    """

    def __init__(self, cache_time: float = 10.0, tolerance: float = 0.0):
        if not cache_time > 0:
            raise ValueError(f"cache_time must be > 0, got {cache_time!r}")
        if not tolerance >= 0:
            raise ValueError(f"tolerance must be >= 0, got {tolerance!r}")
        self.cache_time = float(cache_time)
        self.tolerance = float(tolerance)
        self._links: dict[str, _Link] = {}
        self._lock = threading.Lock()

    def set_transform(self, parent: str, child: str, translation: Sequence[float],
                      rotation: Sequence[float], stamp: float, static: bool = False) -> None:
        """Add the pose of ``child`` in ``parent`` (translation xyz, quaternion x y z w) at
        time ``stamp`` [s]. A child with a new parent, or changing between static and
        dynamic, starts a new history (each frame has one parent, as in tf2). Raises
        ValueError for an empty or self-referencing frame name or a non-finite pose."""
        parent, child = _clean(parent), _clean(child)
        if not parent or not child:
            raise ValueError(f"transform with an empty frame name ({parent!r} -> {child!r})")
        if parent == child:
            raise ValueError(f"transform from frame {child!r} to itself")
        xyz = np.asarray(translation, dtype=float).reshape(3)
        if not np.all(np.isfinite(xyz)):
            raise ValueError(f"transform {parent!r} -> {child!r}: translation not finite")
        try:
            quat, _ = normalize_quaternion(rotation)
        except IKError as exc:
            raise ValueError(f"transform {parent!r} -> {child!r}: {exc}") from None
        with self._lock:
            link = self._links.get(child)
            if link is None or link.parent != parent or link.static != static:
                link = self._links[child] = _Link(parent, static)
            link.insert(float(stamp), xyz, quat, self.cache_time)

    def frames(self) -> list[str]:
        """Every frame a transform names, sorted."""
        with self._lock:
            return sorted(set(self._links) | {link.parent for link in self._links.values()})

    def clear(self) -> None:
        with self._lock:
            self._links.clear()

    def _chain(self, frame: str) -> list[str]:
        """``frame``, its parent, ..., the root of its tree."""
        chain = [frame]
        while (link := self._links.get(chain[-1])) is not None:
            chain.append(link.parent)
            if len(chain) > MAX_DEPTH:
                raise ValueError(f"the frame tree above {frame!r} has a loop")
        return chain

    def lookup(self, target: str, source: str, time: float | None = None,
               tolerance: float | None = None) -> np.ndarray:
        """The 4x4 pose of ``source`` in ``target`` (so p_target = T @ p_source) at
        ``time`` [s], or at the latest common time when ``time`` is None; ``tolerance``
        overrides the buffer's for this lookup. Raises
        UnknownFrameError, DisconnectedFramesError or ExtrapolationError, whose message
        names the frames and the reason."""
        target, source = _clean(target), _clean(source)
        tolerance = self.tolerance if tolerance is None else float(tolerance)
        if target == source:
            return np.eye(4)
        with self._lock:
            known = set(self._links) | {link.parent for link in self._links.values()}
            unknown = [f for f in (source, target) if f not in known]
            if unknown:
                listed = sorted(known)
                more = f" and {len(listed) - 20} more" if len(listed) > 20 else ""
                raise UnknownFrameError(target, source, (
                    f"{' and '.join(repr(f) for f in unknown)} "
                    f"{'is' if len(unknown) == 1 else 'are'} not in the tf tree (known "
                    f"frames: {listed[:20] or 'none'}{more})"))
            try:
                up_source, up_target = self._chain(source), self._chain(target)
            except ValueError as exc:
                raise DisconnectedFramesError(target, source, str(exc)) from None
            if up_source[-1] != up_target[-1]:
                raise DisconnectedFramesError(target, source, (
                    f"{source!r} is in the tree of {up_source[-1]!r}, {target!r} in the "
                    f"tree of {up_target[-1]!r}"))
            on_target_side = set(up_target)
            k = next(i for i, f in enumerate(up_source) if f in on_target_side)
            ancestor = up_source[k]
            path_source = up_source[:k]                        # children below ancestor
            path_target = up_target[:up_target.index(ancestor)]
            links = [(f, self._links[f]) for f in path_source + path_target]
            dynamic = [(f, link) for f, link in links if not link.static]
            if time is None and dynamic:
                time = min(link.stamps[-1] for _, link in dynamic)   # latest common time
            poses = {}
            for f, link in links:
                T = link.at(time if time is not None else 0.0, tolerance)
                if T is None:
                    raise ExtrapolationError(target, source, _extrapolation(
                        f, link, time, tolerance, self.cache_time))
                poses[f] = T
        ancestor_source = np.eye(4)
        for f in reversed(path_source):
            ancestor_source = ancestor_source @ poses[f]
        ancestor_target = np.eye(4)
        for f in reversed(path_target):
            ancestor_target = ancestor_target @ poses[f]
        return _inverse(ancestor_target) @ ancestor_source


def _extrapolation(child: str, link: _Link, t: float, tolerance: float,
                   cache_time: float) -> str:
    first, last = link.stamps[0], link.stamps[-1]
    where = (f"{t - last:.3f} s into the future of its newest transform"
             if t > last else f"{first - t:.3f} s before its oldest transform (transforms "
                              f"are kept {cache_time:g} s)")
    return (f"time {t:.6f} is {where} on link {link.parent!r} -> {child!r} "
            f"(data {first:.6f} .. {last:.6f}, tolerance {tolerance:g} s)")
