"""ament_python package vps_centroid (core + nodes) and vps_analysis (offline tool)."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "vps_centroid"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["vps_centroid", "vps_centroid.*", "vps_analysis", "vps_analysis.*"]),
    package_data={"vps_centroid": ["data/*.yaml", "data/*.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.24",
        "opencv-python-headless>=4.8",
        "scipy>=1.10",
        "matplotlib>=3.6",
        "PyYAML>=6",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "zstandard>=0.21",               # the reader decompresses chunks itself (both come with mcap)
        "lz4>=4",
        "rosbags>=0.10",
        "statsmodels>=0.14",
        "AllanTools>=2019.9",
        "tqdm>=4.60",
        "pyarrow>=14",
        "numba>=0.60",
        "threadpoolctl>=3.1",
        # the recordings' chunk CRC-32 (3x zlib's; the reader falls back to zlib without it)
        "isal>=1.6",
    ],
    extras_require={
        # The ROS 2 Jazzy wheels, for machines without an apt-installed ROS. `colcon build`
        # on a robot does not install extras, so it never pulls these.
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "test": ["pytest>=7", "ruff>=0.6", "duckdb>=1.0"],
        # `vps_analysis batch` (fleet analysis on Dask): the engine, the table, remote paths.
        "batch": ["dask[distributed]>=2024.1", "pyarrow>=14", "fsspec>=2023.1"],
    },
    zip_safe=True,
    maintainer="vps_centroid developers",
    maintainer_email="dev@vps-centroid.invalid",
    description="Sub-pixel circular feature location, pose and camera-chain accuracy analysis.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "vps_analysis = vps_analysis.cli:console_main",
            "recorder = vps_centroid.ros.recorder:main",
            "centroid_node = vps_centroid.ros.centroid_node:main",
            "synthetic_camera = vps_centroid.ros.synthetic_camera:main",
            "player = vps_centroid.ros.player:main",
            "verify_node = vps_centroid.ros.verify_node:main",
        ],
    },
)
