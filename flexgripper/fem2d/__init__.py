"""Two-dimensional finite elements of the plate: an unstructured triangle mesher (mesher.py)."""
