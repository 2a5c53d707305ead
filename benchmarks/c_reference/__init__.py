"""The batch path's kernel in C, kept as a benchmark (run.py, kernel.c)."""
