"""The project's compiled C cores: plain shared libraries, loaded with ctypes."""

from __future__ import annotations

import ctypes
import importlib.machinery
from pathlib import Path

import riskaware_nav

__all__ = ['load_library']


def load_library(subpackage: str, name: str, what: str) -> ctypes.CDLL:
    """Load the library ``name`` (e.g. ``_astar``) of ``subpackage`` from the package's folders.

    ImportError naming ``what`` it is (e.g. 'the planner core') and how to build it when it is
    not built.
    """
    folders = [Path(folder) / subpackage for folder in riskaware_nav.__path__]
    names = [name + suffix for suffix in importlib.machinery.EXTENSION_SUFFIXES]
    found = [folder / file for folder in folders for file in names if (folder / file).is_file()]
    if not found:
        searched = ', '.join(str(folder) for folder in folders)
        msg = (
            f'{what} {name}.so is not built (searched {searched}): '
            'run `make setup` (colcon build) or `pip install .`'
        )
        raise ImportError(msg)
    return ctypes.CDLL(str(found[0]))
