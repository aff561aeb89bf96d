"""A* on a cost map, with a compiled C core loaded with ctypes (no torch)."""
