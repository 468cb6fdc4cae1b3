"""ament_python setup: `colcon build` puts the executables in lib/tail_buffet_ros (`ros2 run`)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tail_buffet_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={
        f"{PACKAGE}.nodes": ["fastdds_loop.xml"],
        f"{PACKAGE}.analysis": ["report.css", "report_check.js"],
    },
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json")),
        (f"share/{PACKAGE}/config/studies", glob("config/studies/*.yaml")),
    ],
    install_requires=[
        "numpy",
        "scipy",
        "scikit-fem",
        "panelaero",
        "threadpoolctl",
        "control",
        "slycot",
        "matplotlib",
        "PyYAML",
        "dask",
        "distributed",
        "foxglove-sdk",
        "setuptools",
    ],
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="tail_buffet_ros maintainers",
    description="SIL suite for piezoelectric vertical-tail buffeting alleviation",
    license="BSD-3-Clause",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "tail-buffet = tail_buffet_ros.cli.main:main",
            "plant_node = tail_buffet_ros.nodes.plant_node:main",
            "controller_node = tail_buffet_ros.nodes.controller_node:main",
            "recorder_node = tail_buffet_ros.nodes.recorder_node:main",
            "foxglove_node = tail_buffet_ros.nodes.foxglove_node:main",
        ],
    },
)
