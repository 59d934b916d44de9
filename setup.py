"""ament_python package more_ros (also a plain pip package: `pip install -e .[dev]`)."""
import runpy
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "more_ros"

# The node executables' one table (read, not imported: the package is not installed yet).
NODES = runpy.run_path(str(Path(__file__).resolve().parent / "more_ros" / "node_main.py"))["NODES"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["more_ros", "more_ros.*", "sim_bridge", "sim_bridge.*"]),
    package_data={"more_ros": ["assets/*", "assets/**/*", "model/vocab.txt"], "sim_bridge": ["assets/*"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    python_requires=">=3.10",
    # torch is installed first, pinned to the CPU build (see Makefile); this range admits it.
    install_requires=[
        "numpy>=1.26",
        "mujoco==4.0.0",
        "ros-jazzy-rclpy[fastrtps]",
        "ros-jazzy-common-interfaces",
        "rosbags==0.11.9",
        "torch>=2.13,<2.14",
        "transformers==5.23.0",
        "safetensors>=0.4",
        "pyarrow>=15",
        "pyyaml>=6",
        "tqdm>=4.60",
        "tensorboard>=2.15",
        "matplotlib>=3.8",
        "imageio>=2.30",
        "av>=12",
        "pillow>=10",
        # the ONNX Runtime inference engine (more_ros.model.onnx_decoder): torch.onnx's exporter
        # needs onnx and onnxscript; all three MIT / Apache-2.0
        "onnxruntime==1.30.0",
        "onnx>=1.18",
        "onnxscript==0.7.2",
    ],
    extras_require={"dev": ["pytest>=8", "pytest-timeout>=2.3"]},
    zip_safe=True,
    entry_points={
        "console_scripts": ["more-ros=more_ros.cli:main"] + [f"{n}={t}" for n, t in NODES.items()],
    },
)
