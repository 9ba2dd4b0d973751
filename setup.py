from glob import glob

from setuptools import find_packages, setup

package_name = "ros2_residual_ik"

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
    entry_points={
        "console_scripts": [
            "residual-ik = ros2_residual_ik.cli:main",
            "residual_ik_node = ros2_residual_ik.ros:main",
            "residual_ik_mock_controller = ros2_residual_ik.ros.mock_controller:main",
        ],
    },
)
