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
KERNEL_MODULES = ("clock", "kinematics", "objectives", "redundancy", "residuals", "steps")
_STAMP = "kernel-sources.sha256"


def _cache_dir(package_dir: Path) -> Path:
    custom = os.environ.get("NUMBA_CACHE_DIR")
    if custom:
        # numba mirrors the source tree below NUMBA_CACHE_DIR
        return Path(custom) / package_dir.resolve().relative_to(
            package_dir.resolve().anchor)
    return package_dir / "__pycache__"


def check(package_dir: Path | None = None) -> None:
    """Remove stale kernel caches (see the module docstring); never raises."""
    try:
        package_dir = Path(__file__).resolve().parent if package_dir is None \
            else Path(package_dir)
        digest = hashlib.sha256()
        for name in KERNEL_MODULES:
            digest.update((package_dir / f"{name}.py").read_bytes())
        stamp = digest.hexdigest()
        cache = _cache_dir(package_dir)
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
