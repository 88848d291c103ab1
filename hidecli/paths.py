"""Where the shipped layouts and zoo live (the repository root, or $HIDE_HOME in a container)."""

from __future__ import annotations

import os
from pathlib import Path

HOME = Path(os.environ.get("HIDE_HOME", Path(__file__).resolve().parent.parent))
LAYOUTS_DIR = HOME / "layouts"
ZOO_DIR = HOME / "zoo"
