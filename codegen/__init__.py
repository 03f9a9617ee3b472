"""Code generation: models/ -> generated/ (C + manifest), and the ctypes loader."""
