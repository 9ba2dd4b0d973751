"""Text input of the command line (poses, joint vectors, names); no ROS needed."""
from __future__ import annotations

import math
import re

from ..errors import IKError, InvalidTargetError
from .transforms import normalize_quaternion

_SEPARATORS = re.compile(r"[\s,;]+")


class ParseError(IKError, ValueError):
    """Text that is not what the option expects; the message names the option."""


def parse_numbers(text, what: str = "value") -> list[float]:
    """Finite numbers from text such as ``"1 2 3"``, ``"1, 2, 3"`` or ``"[1, 2, 3]"``."""
    if text is None:
        raise ParseError(f"{what}: no numbers given")
    if isinstance(text, (list, tuple)):
        text = " ".join(str(t) for t in text)
    stripped = text.strip().strip("[]()").strip()
    values = []
    for word in _SEPARATORS.split(stripped):
        if not word:
            continue
        try:
            value = float(word)
        except ValueError:
            raise ParseError(f"{what}: {word!r} is not a number (got {text!r})") from None
        if not math.isfinite(value):
            raise ParseError(f"{what}: {word!r} is not a finite number")
        values.append(value)
    if not values:
        raise ParseError(f"{what}: no numbers given")
    return values


def parse_pose(text, position_only: bool = False, what: str = "--target"
               ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(position, unit quaternion (x, y, z, w)) from ``"x y z qx qy qz qw"``; with
    ``position_only`` also ``"x y z"`` (the orientation is then the identity)."""
    values = parse_numbers(text, what)
    if len(values) == 7:
        try:
            quat, _ = normalize_quaternion(values[3:])
        except InvalidTargetError as exc:
            raise ParseError(f"{what}: {exc}") from None
        return tuple(values[:3]), tuple(float(v) for v in quat)
    if len(values) == 3 and position_only:
        return tuple(values), (0.0, 0.0, 0.0, 1.0)
    hint = " (or 3 with --position-only)" if not position_only else " or 3"
    raise ParseError(f"{what} needs 7 numbers \"x y z qx qy qz qw\"{hint}; "
                     f"got {len(values)}: {text!r}")


def parse_joint_names(words, what: str = "--joint-names") -> list[str]:
    """Joint names from words that may themselves hold spaces or commas; no repeats."""
    if not words:
        return []
    if isinstance(words, str):
        words = [words]
    names = []
    for word in words:
        names.extend(n for n in _SEPARATORS.split(word.strip().strip("[]")) if n)
    if len(set(names)) != len(names):
        raise ParseError(f"{what}: names repeat: {names}")
    return names
