"""Keep numba's on-disk cache of the solver kernels consistent with their sources.

numba invalidates a cached function only when the file that defines it changes, not when
a function it calls (and compiled into it) changes in another file: after an edit to
redundancy.py alone, steps.solve_attempt would keep running the old Case 2 code from the
cache. ``check()`` hashes the sources of every module with kernels and, when the hash
differs from the one recorded beside the cache, removes the package's cache files first.
"""
import hashlib
import os
from pathlib import Path

# modules whose kernels call, or are called from, another module's kernels (solver.py's
# kernels call none, and numba itself invalidates them)
KERNEL_MODULES = ("clock", "kinematics", "linalg", "objectives", "redundancy", "residuals",
                  "seeds", "speed_mode", "steps")
_STAMP = "kernel-sources.sha256"


def cache_dir_of(dispatcher) -> Path | None:
    """Where numba caches ``dispatcher``'s compiled code (__pycache__ beside the source,
    or below NUMBA_CACHE_DIR); None when it cannot tell."""
    path = getattr(getattr(dispatcher, "_cache", None), "_cache_path", None)
    return Path(path) if path else None


def check(cache: Path | None, package_dir: Path | None = None) -> None:
    """Remove stale kernel caches from ``cache`` (see the module docstring); never
    raises. ``package_dir`` holds the sources (default: this package)."""
    if cache is None:
        return
    try:
        cache = Path(cache)
        package_dir = Path(__file__).resolve().parent if package_dir is None \
            else Path(package_dir)
        digest = hashlib.sha256()
        for name in KERNEL_MODULES:
            digest.update((package_dir / f"{name}.py").read_bytes())
        stamp = digest.hexdigest()
        marker = cache / _STAMP
        if marker.is_file() and marker.read_text().strip() == stamp:
            return
        if cache.is_dir():
            for f in cache.iterdir():
                if f.suffix in (".nbi", ".nbc") and f.name.split(".")[0] in KERNEL_MODULES:
                    f.unlink(missing_ok=True)
        cache.mkdir(parents=True, exist_ok=True)
        tmp = cache / f"{_STAMP}.{os.getpid()}"
        tmp.write_text(stamp)
        os.replace(tmp, marker)
    except OSError:      # a read-only install: numba then does not cache there either
        pass
