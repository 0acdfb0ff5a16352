"""mo2mo: the command line of the graph (main.py)."""
