"""Packaging for handarm_ros.

One setup.py serves both colcon (ament_python: `colcon build`, then
`ros2 run handarm_ros <script>`) and plain pip (`pip install .` into a venv).
"""
from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE_NAME = 'handarm_ros'
HERE = os.path.dirname(os.path.abspath(__file__))

# Console scripts, one 'name = module:function' per line: add new ones here.
CONSOLE_SCRIPTS = [
    'handarm = handarm_ros.cli:main',
    'trajectory_generator = handarm_ros.entry:trajectory_generator',
    'hardware_sim = handarm_ros.entry:hardware_sim',
    'kinematics = handarm_ros.entry:kinematics',
    'inverse_dynamics = handarm_ros.entry:inverse_dynamics',
    'bringup = handarm_ros.entry:bringup',
    'vibration_monitor = handarm_ros.entry:vibration_monitor',
    'recorder = handarm_ros.entry:recorder',
    'player = handarm_ros.entry:player',
    'live_view = handarm_ros.entry:live_view',
]


def _files(pattern):
    # Relative to this file (setuptools wants relative data_files paths), and
    # sorted so builds are reproducible whatever the filesystem order.
    return sorted(glob(pattern, root_dir=HERE))


def _data_files():
    files = [
        # The ament index marker is what lets ROS tools (ros2 run,
        # ament_index_python) find the package in an install prefix.
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        # The default model/config YAMLs. For a pip venv this lands in
        # <venv>/share/handarm_ros/config, i.e. sys.prefix/share/...
        ('share/' + PACKAGE_NAME + '/config', _files('config/*.yaml')),
    ]
    launch = _files('launch/*.py')
    if launch:
        files.append(('share/' + PACKAGE_NAME + '/launch', launch))
    return files


setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    description=('ROS 2 Jazzy node suite and offline toolkit for an anthropomorphic '
                 '7-DOF arm with a 5-finger, 6-mobility hand'),
    maintainer='handarm developers',
    maintainer_email='dev@handarm.local',
    license='Apache-2.0',
    python_requires='>=3.10',
    # include= rather than only exclude=: test/, bench/ and stray build
    # trees (build/, install/ of colcon) must never become top-level packages.
    packages=find_packages(include=[PACKAGE_NAME, PACKAGE_NAME + '.*'],
                           exclude=['test', 'test.*', 'bench', 'bench.*']),
    data_files=_data_files(),
    # PEP 561: the package's type hints are for its users' type checkers too
    package_data={PACKAGE_NAME: ['py.typed']},
    # rclpy and the message packages are deliberately absent: they come from
    # ROS (apt) or the ros-jazzy-* wheels pinned in requirements.txt, and pip
    # metadata for them does not exist on an apt-based ROS install.
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'PyYAML>=6.0',
        'matplotlib>=3.8',
        'rosbags>=0.10',
        'mcap>=1.1',
        'foxglove-sdk>=0.30',
        'numba>=0.60',
    ],
    tests_require=['pytest'],
    extras_require={'test': ['pytest']},
    # numba writes its compiled cache next to the modules
    zip_safe=False,
    entry_points={
        'console_scripts': CONSOLE_SCRIPTS,
    },
)
