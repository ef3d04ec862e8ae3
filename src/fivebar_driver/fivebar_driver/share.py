"""Where the driver package's installed files are: its ``share/fivebar_driver`` folders.

Pure Python. The simulation profiles and the CiA 402 EDS are installed there (setup.py
``data_files``); a source checkout falls back to the files in the tree.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = 'fivebar_driver'
#: The package's folder in a source checkout (``src/fivebar_driver``), beside its config/.
SOURCE_PACKAGE = Path(__file__).resolve().parents[1]
#: The checkout's root (config/ with the driver and simulation YAML files).
SOURCE_ROOT = SOURCE_PACKAGE.parents[1]


def share_directories() -> list[Path]:
    """Candidate ``share/fivebar_driver`` directories, in search order."""
    dirs = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and Path(prefix, 'share', 'ament_index', 'resource_index', 'packages',
                           PACKAGE).is_file():
            dirs.append(Path(prefix, 'share', PACKAGE))
    return dirs
