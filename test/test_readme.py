"""The README's parameter table is the one ros/parameters.py generates."""
import os
import re

import pytest

from conftest import ROOT

pytest.importorskip("rcl_interfaces.msg")

from ros2_residual_ik.ros import parameters  # noqa: E402


def test_readme_parameter_table_is_generated_from_the_parameter_table():
    text = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    block = re.search(r"<!-- parameters:begin -->\n(.*?)\n?<!-- parameters:end -->", text,
                      re.S)
    assert block, "README lacks the parameters:begin/end markers"
    assert block.group(1).strip() == parameters.markdown_table().strip(), (
        "README parameter table is stale: paste the output of "
        "`python -m ros2_residual_ik.ros.parameters`")
    for spec in parameters.SPECS.values():       # every declared parameter has a row
        assert f"| `{spec.name}` |" in block.group(1)
