"""pip install of the core library and the riskaware-nav CLI, for machines without ROS.

On a ROS 2 machine, build with ``colcon build`` instead (CMakeLists.txt): that also generates
the messages and installs the nodes for ``ros2 run``.
"""

from setuptools import Extension, find_packages, setup
from setuptools.command.build_ext import build_ext


class BuildCtypesLibrary(build_ext):
    """Build plain C shared libraries that Python loads with ctypes (no module init function)."""

    def get_export_symbols(self, ext: Extension) -> list[str]:
        """Export the library's own functions, not a ``PyInit_`` function it lacks."""
        return list(ext.export_symbols)


setup(
    packages=find_packages(include=['riskaware_nav', 'riskaware_nav.*']),
    package_data={'riskaware_nav': ['py.typed', 'perception/weights/*']},
    # The planner's and the fusion's compiled cores (planning/planner.py, maps/fusion.py).
    ext_modules=[
        Extension(
            'riskaware_nav.planning._astar',
            ['riskaware_nav/planning/_astar.c'],
            export_symbols=['ra_astar'],
        ),
        Extension(
            'riskaware_nav.maps._fusion',
            ['riskaware_nav/maps/_fusion.c'],
            export_symbols=['ra_fuse'],
            libraries=['m'],
        ),
    ],
    cmdclass={'build_ext': BuildCtypesLibrary},
    entry_points={'console_scripts': ['riskaware-nav = riskaware_nav.cli:main']},
)
