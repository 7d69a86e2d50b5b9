"""ament_python package definition of trackerpose_ros (also pip-installable)."""

import os
import runpy
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.build_ext import build_ext

PACKAGE = 'trackerpose_ros'
COMPILATION = runpy.run_path(os.path.join(os.path.dirname(os.path.abspath(__file__)), PACKAGE,
                                          'compilation.py'))


# setup.py commands that build extensions (pip's PEP 517 hooks and colcon use these).
BUILD_COMMANDS = {'build', 'build_ext', 'bdist_wheel', 'editable_wheel', 'develop', 'install'}
# SHA-256 of each source as mypyc translated it; recorded once its extension is built.
TRANSLATED = {}


def compiled_extensions():
    """The per-trigger modules (``trackerpose_ros.compilation``) as mypyc extensions, if mypyc
    is at hand and TRACKERPOSE_PURE_PYTHON is not set; none otherwise (the sources run)."""
    if os.environ.get(COMPILATION['PURE_PYTHON_ENV'], '') not in ('', '0'):
        return []
    if not BUILD_COMMANDS.intersection(sys.argv[1:]):
        return []  # metadata only (egg_info, sdist, ...): no need to type-check and translate
    try:
        from mypyc.build import mypycify
    except ImportError:
        return []
    TRANSLATED.update(COMPILATION['source_digests']())
    here = os.path.dirname(os.path.abspath(__file__))
    sources = [os.path.relpath(COMPILATION['source_path'](m), here)
               for m in COMPILATION['COMPILED_MODULES']]
    return mypycify(sources + ['--ignore-missing-imports', '--follow-imports=silent'],
                    opt_level='3', group_name=PACKAGE)


class BuildAndRecord(build_ext):
    """``build_ext`` that records the translated sources only after their extensions are
    built: a build that fails leaves the old record, so the old extensions count as stale."""

    def run(self):
        super().run()
        if TRANSLATED:
            COMPILATION['write_manifest'](TRANSLATED)  # the source tree (editable installs)
            built = os.path.join(self.build_lib, PACKAGE)
            if not self.inplace and os.path.isdir(built):
                COMPILATION['write_manifest'](TRANSLATED, os.path.join(built,
                                                                       'compiled_sources.json'))


# The executables of CONTRACT.md, one module each under trackerpose_ros/nodes/.
NODES = [
    'trigger_clock', 'robot_motion', 'tracker_head', 'psd_adc_emulator', 'fpga_centroid',
    'imu_publisher', 'encoder_publisher', 'environment_sensors', 'environment_compensator',
    'ekf_fusion', 'mirror_controller', 'bag_recorder', 'bag_player',
]

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['compiled_sources.json']},
    ext_modules=compiled_extensions(),
    cmdclass={'build_ext': BuildAndRecord},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/config/scenarios', glob('config/scenarios/*.yaml')),
    ],
    python_requires='>=3.10',
    install_requires=[
        'setuptools',
        'ros-jazzy-rclpy[fastrtps]>=7.1,<8',
        'ros-jazzy-common-interfaces>=5.3,<6',
        'ros-jazzy-std-srvs>=5.3,<6',
        'ros-jazzy-ament-index-python>=1.8,<2',
        'numpy>=1.26,<3',
        'scipy>=1.11,<2',
        'filterpy>=1.4.5,<3',
        'control>=0.10,<0.11',
        'rosbags>=0.10,<0.12',
        'mcap>=1.2,<2',
        'mcap-ros2-support>=0.5,<0.7',
        'matplotlib>=3.7,<4',
        'pyyaml>=6,<7',
        'mypy_extensions>=1.0,<2',  # mypyc_attr marks of the compiled modules (no-ops in Python)
    ],
    extras_require={
        'test': [
            'pytest>=8,<10',
            'pytest-timeout>=2.2,<3',
            'hypothesis>=6.100,<7',
            'ruff>=0.5,<1',
            'colcon-common-extensions>=0.3,<0.4',
            'ros-jazzy-test-msgs>=2.0,<3',
            'mypy==2.4.1',  # colcon build compiles as pip does (pyproject.toml)
        ],
    },
    zip_safe=True,
    maintainer='trackerpose_ros developers',
    maintainer_email='trackerpose@example.com',
    description='Laser-tracker robot-pose measurement rig emulator for ROS 2 Jazzy',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [f'{n} = {PACKAGE}.nodes.{n}:main' for n in NODES]
        + [f'trackerpose = {PACKAGE}.cli:main'],
        'pytest11': [f'trackerpose_ros = {PACKAGE}.testing.plugin'],
    },
)
