import os
import subprocess
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

package_name = "ros2_residual_ik"


class InstallAndCompile(install):
    """``install``, then the solver's numba kernels compiled into the cache beside the
    installed sources (python -m ros2_residual_ik.ik.precompile), so that the installed
    node loads them at its first start instead of compiling for over a minute. This is
    the step of ``colcon build`` (setup.py install --prefix ...). Skipped for a staged
    install (--root: wheel builds, packaging) and with RESIDUAL_IK_PRECOMPILE=0; a failed
    compile leaves the node to compile at its first start."""

    def run(self):
        super().run()
        if self.root or os.environ.get("RESIDUAL_IK_PRECOMPILE", "1") == "0":
            return
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (self.install_lib, env.get("PYTHONPATH")) if p)
        print("compiling the solver kernels into the install tree (about 1-2 minutes; "
              "RESIDUAL_IK_PRECOMPILE=0 skips it)", flush=True)
        # the robot file from the source tree: the installed share/ is not on the ament
        # index until the build is sourced
        robot = os.path.abspath(os.path.join(os.path.dirname(__file__), "config",
                                             "seed_7dof.yaml"))
        done = subprocess.run([sys.executable, "-m", f"{package_name}.ik.precompile",
                               "--robot", robot, "--every", "15"],
                              cwd=self.install_lib, env=env, check=False)
        if done.returncode:
            print(f"compiling the solver kernels failed ({done.returncode}); the node will "
                  "compile them at its first start", flush=True)

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=[package_name, f"{package_name}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", glob("config/*.yaml") + glob("config/*.rviz")),
        (f"share/{package_name}/config/urdf", glob("config/urdf/*.urdf")),
        (f"share/{package_name}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools", "numpy", "scipy", "pyyaml", "numba", "ruckig"],
    zip_safe=True,
    maintainer="ros2_residual_ik maintainers",
    maintainer_email="maintainers@residual-ik.org",
    description="Residual-based generalized inverse kinematics (Goldenberg et al. 1985) "
                "as a ROS 2 service node.",
    license="Apache-2.0",
    extras_require={"test": ["pytest", "hypothesis"],
                    "bench": ["matplotlib"]},
    cmdclass={"install": InstallAndCompile},
    entry_points={
        "console_scripts": [
            "residual-ik = ros2_residual_ik.cli:main",
            "residual_ik_node = ros2_residual_ik.ros:main",
            "residual_ik_mock_controller = ros2_residual_ik.ros.mock_controller:main",
        ],
    },
)
