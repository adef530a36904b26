"""Stage 9: every part a maker prints and casts (see build.py)."""
