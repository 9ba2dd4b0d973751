"""Keep numba's on-disk cache of the solver kernels consistent with their sources.

numba invalidates a cached function only when the file that defines it changes, not when
a function it calls (and compiled into it) changes in another file: after an edit to
redundancy.py alone, steps.solve_attempt would keep running the old Case 2 code from the
cache. ``check()`` hashes the sources of every module with kernels and, in each folder
that holds their caches, removes those modules' cache files when the hash differs from
the one recorded there. The modules may sit in several folders; each one's cache is
where numba puts it (``__pycache__`` beside the source, or below NUMBA_CACHE_DIR).

numba loads a cached kernel at the kernel's first call, so the check must come before
any kernel that calls another module's kernels runs. ``ensure_checked()`` runs it once
per process, and the ik layer calls it where Python first reaches such kernels:
``Solver``, ``SeedTable`` and ``Objective`` construction. Importing the package deletes
nothing.
"""
import hashlib
import importlib
import os
import threading
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

# modules whose kernels call, or are called from, another module's kernels (solver.py's
# kernels call none, and numba itself invalidates them)
KERNEL_MODULES = ("ros2_residual_ik.model.kinematics", "ros2_residual_ik.ik.clock",
                  "ros2_residual_ik.ik.linalg", "ros2_residual_ik.ik.objectives",
                  "ros2_residual_ik.ik.redundancy", "ros2_residual_ik.ik.residuals",
                  "ros2_residual_ik.ik.seeds", "ros2_residual_ik.ik.speed_mode",
                  "ros2_residual_ik.ik.steps")
_STAMP = "kernel-sources.sha256"

Kernels = Iterable[ModuleType | tuple]


def cache_dir_of(dispatcher) -> Path | None:
    """Where numba caches ``dispatcher``'s compiled code (__pycache__ beside the source,
    or below NUMBA_CACHE_DIR); None when it cannot tell."""
    path = getattr(getattr(dispatcher, "_cache", None), "_cache_path", None)
    return Path(path) if path else None


def kernel_files(module: ModuleType) -> tuple[Path, Path | None]:
    """(source file, numba's cache folder) of a module with cached kernels: the folder of
    the first kernel the module itself defines (None when it defines none)."""
    source = Path(module.__file__).resolve()
    for value in vars(module).values():
        func = getattr(value, "py_func", None)
        if func is not None and getattr(func, "__module__", None) == module.__name__:
            cache = cache_dir_of(value)
            if cache is not None:
                return source, cache
    return source, None


def check(kernels: Kernels) -> None:
    """Remove stale kernel caches (see the module docstring); never raises. ``kernels``:
    every kernel module, as a module object or a (source file, cache folder or None)
    pair."""
    try:
        pairs = [kernel_files(k) if isinstance(k, ModuleType)
                 else (Path(k[0]), None if k[1] is None else Path(k[1])) for k in kernels]
        digest = hashlib.sha256()
        for source, _ in pairs:
            digest.update(source.read_bytes())
    except OSError:      # a source we cannot read: nothing to compare with
        return
    stamp = digest.hexdigest()
    stems: dict[Path, set] = {}
    for source, cache in pairs:
        if cache is not None:
            stems.setdefault(cache, set()).add(source.stem)
    for cache, names in stems.items():
        try:
            _check_folder(cache, names, stamp)
        except OSError:  # a read-only install: numba then does not cache there either
            pass


def _check_folder(cache: Path, names: set, stamp: str) -> None:
    """Drop the cache files of the modules ``names`` from ``cache`` unless its recorded
    stamp is ``stamp``; then record ``stamp``."""
    marker = cache / _STAMP
    if marker.is_file() and marker.read_text().strip() == stamp:
        return
    if cache.is_dir():
        for f in cache.iterdir():
            if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in names:
                f.unlink(missing_ok=True)
    cache.mkdir(parents=True, exist_ok=True)
    tmp = cache / f"{_STAMP}.{os.getpid()}"
    tmp.write_text(stamp)
    os.replace(tmp, marker)


_checked = False
_lock = threading.Lock()


def ensure_checked() -> None:
    """``check`` of KERNEL_MODULES, once per process (cheap after the first call)."""
    global _checked
    if _checked:
        return
    with _lock:
        if not _checked:
            check([importlib.import_module(name) for name in KERNEL_MODULES])
            _checked = True
