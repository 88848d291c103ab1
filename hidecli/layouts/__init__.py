"""Layouts: grids of wall/free blocks with a start and a goal, their file format, named layouts and generators."""

from hidecli.layouts.model import Layout, bfs_distances, FORMAT, FAMILIES
from hidecli.layouts.fileformat import read_layouts, write_layouts
from hidecli.layouts.resolve import load_layouts, load_layout

__all__ = ["Layout", "bfs_distances", "FORMAT", "FAMILIES", "read_layouts", "write_layouts",
           "load_layouts", "load_layout"]
