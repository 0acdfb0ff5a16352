"""The control room: the loop's per-period work compiled (compiled.py, _periods.c), beside the
Python reference in core/ (control.py, control_loop.py) and robots/, which it must equal."""
