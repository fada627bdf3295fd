import glob
import os

from setuptools import find_packages, setup

HERE = os.path.dirname(os.path.abspath(__file__))


def bag_files():
    """(share dir, files) of bags/: the golden bags that `deorbit bags list --markdown` reads."""
    out = [("share/deorbit_guidance/bags", ["bags/README.md"])]
    for meta in sorted(glob.glob(os.path.join(HERE, "bags", "*", "metadata.yaml"))):
        bag = os.path.relpath(os.path.dirname(meta), HERE)
        files = sorted(os.path.relpath(f, HERE) for f in glob.glob(os.path.join(HERE, bag, "*")))
        out.append((f"share/deorbit_guidance/{bag}", files))
    return out


setup(
    name="deorbit_guidance",
    version="0.1.0",
    description="Autonomous optimal finite-thrust deorbit guidance (Baldwin 2010) for ROS 2",
    packages=find_packages(include=["deorbit_guidance", "deorbit_guidance.*", "sim_node", "sim_node.*"]),
    python_requires=">=3.10",
    # what the code imports (pinned versions: requirements.txt). rclpy and the ROS message packages
    # come from the ROS install (package.xml), deorbit_msgs from msg_defs/.
    install_requires=["numpy", "scipy", "numba",              # core; numba: the compiled arc kernels
                      "mcap", "pyyaml",                        # recording: MCAP bags, rosbag2 metadata.yaml
                      "mcap-ros2-support",                     # reading a bag older than a message's definition
                      "matplotlib",                            # recording/report.py: run reports (Agg)
                      "cvxpy", "clarabel",                     # convex/socp.py: the SOCP method (Clarabel)
                      "dask", "distributed",                   # montecarlo/distributed.py, cli/fanout.py
                      "pyarrow"],                              # montecarlo/results.py: Parquet rows
    extras_require={"test": ["pytest", "rosbags",                    # an independent bag reader
                             "hypothesis"],                             # validation/fuzz.py
                    "lint": ["ruff", "mypy"]},
    data_files=[
        # ament index marker and manifest, so a ROS install (colcon / ros2 run) finds the package
        ("share/ament_index/resource_index/packages", ["resource/deorbit_guidance"]),
        ("share/deorbit_guidance", ["package.xml"]),
        ("share/deorbit_guidance/config", ["config/guidance.yaml", "config/sim.yaml", "config/dispersions.yaml"]),
        ("share/deorbit_guidance/launch", ["launch/deorbit_sim.launch.py"]),
        # colcon.pkg names this hook: puts lib/deorbit_guidance (the console scripts, where
        # ros2 run looks) on PATH when install/setup.bash is sourced
        ("share/deorbit_guidance/hook", ["resource/scripts_on_path.dsv"]),
    ] + bag_files(),
    entry_points={"console_scripts": ["deorbit = deorbit_guidance.cli:main",
                                     "sim_node = sim_node.node:main",
                                     "guidance_node = deorbit_guidance.nodes.guidance_node:main"]},
)
