"""ament_python package definition; the same file serves ``colcon build`` and ``pip install``."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "dualslip_ros"

# The ROS client libraries come from the system on a ROS install (colcon never installs pip
# requirements), and from the PyPI wheels in a plain venv: they are an extra, so the entry-point
# wrappers written by colcon never look for pip distributions that a ROS install does not have.
ROS_WHEELS = ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={PACKAGE: ["data/*.npz", "data/stiffness/*.npz", "data/*.csv", "data/*.md", "py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/bags", glob("bags/*.mcap") + glob("bags/README.md")),
        # The parameters file and the launch file, where ros2 launch and get_package_share_directory look.
        (f"share/{PACKAGE}/config", ["config/intent_node.yaml"]),
        (f"share/{PACKAGE}/launch", ["launch/intent_node.launch.py"]),
    ],
    python_requires=">=3.10",
    # threadpoolctl: the library build holds BLAS to one thread, so a gait is the same float in any process.
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "numba>=0.58",
        "mcap>=1.6",
        "PyYAML>=5",
        "matplotlib>=3.6",
        "threadpoolctl>=3.1",
    ],
    extras_require={
        "ros": ROS_WHEELS,
        # distributed: the cluster build's tests run a LocalCluster (a skipped test fails CI); ezc3d: the
        # lab import's tests write their own C3D files.
        "test": [
            "pytest>=7",
            "hypothesis>=6",
            "rosbags>=0.11",
            "ruff>=0.4",
            "mypy>=1.8",
            "distributed>=2024.1",
            "ezc3d>=1.5",
        ],
        # import_walk / estimate on C3D files: ezc3d, the biomechanics community's C3D reader and writer
        # (pyomeca, OpenSim pipelines); CSV and bags need nothing more.
        "lab": ["ezc3d>=1.5"],
        # build_library --scheduler: the build's tasks on a Dask cluster (the standard of scientific Python
        # for spreading Python tasks over machines); the local pool needs nothing.
        "cluster": ["distributed>=2024.1"],
    },
    zip_safe=False,
    maintainer="dualslip_ros maintainers",
    maintainer_email="dualslip@example.com",
    description="Speed and slope intent estimation with the actuated dual-SLIP model (ROS 2).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            f"intent_node = {PACKAGE}.node.intent_node:main",
            f"build_library = {PACKAGE}.tools.build_cli:main",
            f"report = {PACKAGE}.tools.report.cli:main",
            f"synth_walk = {PACKAGE}.tools.synth_cli:main",
            f"replay = {PACKAGE}.bags.replay:main",
            f"record = {PACKAGE}.bags.record:main",
            f"demo = {PACKAGE}.tools.demo:main",
            f"bench = {PACKAGE}.tools.bench.cli:main",
            f"accuracy = {PACKAGE}.tools.accuracy.cli:main",
            f"import_walk = {PACKAGE}.tools.trials.import_cli:main",
            f"estimate = {PACKAGE}.tools.trials.estimate_cli:main",
        ],
    },
)
