"""flexgripper: ament_python package for ROS 2 Jazzy, and a plain pip package without ROS."""

from glob import glob

from setuptools import find_packages, setup

package_name = "flexgripper"

setup(
    name=package_name,
    version="0.1.0",
    description="Compliant micro-gripper (flexure hinges) as a real-time virtual device: "
                "hinge and mechanism models, simulation, identification, control, MCAP.",
    long_description=open("README.md", encoding="utf-8").read(),
    long_description_content_type="text/markdown",
    license="Apache-2.0",
    maintainer="flexgripper maintainers",
    maintainer_email="maintainers@users.noreply.flexgripper.example",
    packages=find_packages(include=["flexgripper", "flexgripper.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.py"))),
    ],
    python_requires=">=3.10",
    install_requires=[
        "setuptools",
        "numpy>=1.26",
        "scipy>=1.11",
        "control>=0.10",
        "mcap>=1.6",
        "mcap-ros2-support>=0.6,<0.7",   # its decoder reads layouts of other programs
        "rosbags>=0.10",                 # the Jazzy typestore: message CDR (flexgripper.msgs)
        "PyYAML>=6.0",
        "matplotlib>=3.6",
        "scikit-fem>=10",
        "threadpoolctl>=3.1",            # the re-simulation's BLAS on one thread
    ],
    extras_require={"test": ["pytest>=7", "hypothesis>=6.80"]},
    tests_require=["pytest"],
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "flexgripper = flexgripper.cli:main",
            "sim_node = flexgripper.ros.sim_node:main",
            "recorder_node = flexgripper.ros.recorder_node:main",
            "controller_node = flexgripper.ros.controller_node:main",
        ],
    },
)
