"""pip install of the core library and the riskaware-nav CLI, for machines without ROS.

On a ROS 2 machine, build with ``colcon build`` instead (CMakeLists.txt): that also generates
the messages and installs the nodes for ``ros2 run``.
"""

from setuptools import find_packages, setup

setup(
    packages=find_packages(include=['riskaware_nav', 'riskaware_nav.*']),
    package_data={'riskaware_nav': ['py.typed', 'weights/*']},
    entry_points={'console_scripts': ['riskaware-nav = riskaware_nav.cli:main']},
)
