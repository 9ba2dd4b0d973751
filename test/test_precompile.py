"""python -m ros2_residual_ik.ik.precompile: what the set-up and colcon build's install step
run to put the solver's kernels into numba's cache before the first start."""
import io

import pytest

from ros2_residual_ik.ik import precompile


def test_each_part_reports_how_its_kernels_came():
    out = io.StringIO()
    times = precompile.compile_kernels(("node", "modes"), "seed_7dof", every=60.0, out=out)
    assert set(times) == {"node", "modes"} and all(t >= 0 for t in times.values())
    lines = out.getvalue().splitlines()
    for part in ("node", "modes"):
        line = next(x for x in lines if x.strip().startswith(f"{part}:"))
        assert "compiled in" in line or "loaded from numba's cache in" in line, line


def test_an_unknown_part_or_robot_is_refused(capsys):
    with pytest.raises(SystemExit):
        precompile.main(["--parts", "node,everything"])
    assert "unknown part 'everything'" in capsys.readouterr().err
    with pytest.raises(Exception, match="no robot file"):
        precompile.main(["--parts", "node", "--robot", "no_such_robot"])
