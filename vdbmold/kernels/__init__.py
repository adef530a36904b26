"""numba kernels, each module named for what it computes. A kernel takes plain contiguous arrays
and scalars and never raises; the analysis and parts modules that call it check their input
(docs/method.md, "Layout of the code"). kernels/fast_winding.py also holds `WindingTree`, which
checks, sorts and builds for its kernels."""
