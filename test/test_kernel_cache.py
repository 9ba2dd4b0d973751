"""numba re-checks only the defining file of a cached kernel; kernel_cache drops the kernel
caches when any kernel module's source changes, in every folder that holds them, and runs
where Python first reaches the kernels, not on import."""
import hashlib
import importlib
import os
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

from ros2_residual_ik.ik import kernel_cache

from conftest import ROOT


def plant(folder, names):
    """Fake cache files of modules ``names`` (and one .pyc) in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    files = []
    for name in names:
        files += [folder / f"{name}.kernel-60.py311.nbi", folder / f"{name}.kernel-60.py311.1.nbc"]
    for f in files + [folder / "x.cpython-311.pyc"]:
        f.write_text("x")
    return files


def test_guard_drops_caches_of_changed_sources(tmp_path):
    sources = [tmp_path / f"{name}.py" for name in ("kinematics", "redundancy", "steps")]
    for s in sources:
        s.write_text(f"# {s.stem}\n")
    cache = tmp_path / "__pycache__"
    stale = plant(cache, ["steps"])
    kernels = [(s, cache) for s in sources]
    kernel_cache.check(kernels)            # no stamp yet: treated as changed
    assert not any(f.exists() for f in stale) and (cache / "x.cpython-311.pyc").exists()
    stale[0].write_text("x")
    kernel_cache.check(kernels)            # sources unchanged: the cache stays
    assert stale[0].exists()
    sources[1].write_text("# edited\n")
    kernel_cache.check(kernels)            # a callee changed: dropped
    assert not stale[0].exists()


def test_guard_covers_kernel_modules_in_several_folders(tmp_path):
    """A callee in one folder (model/) edited: the caller's caches in another folder
    (ik/) go, and only the listed modules' cache files do."""
    model, ik = tmp_path / "model", tmp_path / "ik"
    model.mkdir()
    ik.mkdir()
    (model / "kinematics.py").write_text("# fk\n")
    (ik / "steps.py").write_text("# iteration\n")
    kernels = [(model / "kinematics.py", model / "__pycache__"),
               (ik / "steps.py", ik / "__pycache__")]
    kernel_cache.check(kernels)
    callers = plant(ik / "__pycache__", ["steps"])
    callees = plant(model / "__pycache__", ["kinematics"])
    unlisted = plant(ik / "__pycache__", ["solver"])
    kernel_cache.check(kernels)            # unchanged: everything stays
    assert all(f.exists() for f in callers + callees + unlisted)
    (model / "kinematics.py").write_text("# fk, edited\n")
    kernel_cache.check(kernels)
    assert not any(f.exists() for f in callers + callees)
    assert all(f.exists() for f in unlisted)
    assert (ik / "__pycache__" / "x.cpython-311.pyc").exists()
    for folder in (model, ik):             # each folder records the sources' hash
        stamp = (folder / "__pycache__" / "kernel-sources.sha256").read_text()
        digest = hashlib.sha256((model / "kinematics.py").read_bytes()
                                + (ik / "steps.py").read_bytes()).hexdigest()
        assert stamp == digest


def test_guard_finds_numba_s_own_caches_of_modules_in_two_folders(tmp_path, monkeypatch):
    """Real kernels: a caller in one folder compiled with a callee from another. The
    modules are handed over as module objects; their cache folders are numba's."""
    tag = f"kc_{uuid.uuid4().hex[:12]}"
    texts = {("lower", "callee"): "@njit(cache=True)\ndef f(x):\n    return x + 1.0\n",
             ("upper", "caller"): f"from {tag}_callee import f\n\n\n@njit(cache=True)\n"
                                  "def g(x):\n    return 2.0 * f(x)\n"}
    for (folder, role), text in texts.items():
        (tmp_path / folder).mkdir()
        (tmp_path / folder / f"{tag}_{role}.py").write_text(
            "from numba import njit\n" + text)
        monkeypatch.syspath_prepend(str(tmp_path / folder))
    callee = importlib.import_module(f"{tag}_callee")
    caller = importlib.import_module(f"{tag}_caller")
    (src_a, cache_a), (src_b, cache_b) = (kernel_cache.kernel_files(m) for m in (callee, caller))
    assert src_a == (tmp_path / "lower" / f"{tag}_callee.py").resolve() and cache_a is not None
    assert src_b.parent != src_a.parent and cache_b is not None and cache_a != cache_b
    kernel_cache.check([callee, caller])
    assert caller.g(1.0) == 4.0            # compiles and writes the caller's cache
    cached = [f for f in cache_b.iterdir() if f.name.startswith(f"{tag}_caller.g")]
    assert any(f.suffix == ".nbi" for f in cached)
    kernel_cache.check([callee, caller])   # unchanged: kept
    assert all(f.exists() for f in cached)
    src_a.write_text(src_a.read_text().replace("x + 1.0", "x + 2.0"))
    kernel_cache.check([callee, caller])   # the callee changed: the caller's cache goes
    assert not any(f.exists() for f in cached)


def test_the_package_s_kernel_modules_and_their_caches():
    """Every module of KERNEL_MODULES is found where it lives, with numba's cache folder
    of its own kernels, and ensure_checked stamped each folder with the sources' hash."""
    kernel_cache.ensure_checked()
    pairs = [kernel_cache.kernel_files(importlib.import_module(m))
             for m in kernel_cache.KERNEL_MODULES]
    digest = hashlib.sha256(b"".join(s.read_bytes() for s, _ in pairs)).hexdigest()
    for source, cache in pairs:
        assert source.is_file() and Path(ROOT) in source.parents
        assert cache is not None and cache.is_dir(), source
        assert (cache / "kernel-sources.sha256").read_text() == digest


def test_importing_the_package_checks_nothing_until_a_solver_is_built():
    """No import side effect: importing every module leaves the check undone (no cache
    file can go); the first Solver runs it, before its kernels load."""
    code = textwrap.dedent("""
        import ros2_residual_ik, ros2_residual_ik.ik.steps, ros2_residual_ik.ik.speed_mode
        from ros2_residual_ik.ik import kernel_cache
        print(kernel_cache._checked)
        from ros2_residual_ik import Joint, Robot, Solver
        Solver(Robot([Joint("a", "revolute")]), restart_seeds="random")
        print(kernel_cache._checked)
    """)
    env = dict(os.environ, PYTHONPATH=ROOT)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True"]
