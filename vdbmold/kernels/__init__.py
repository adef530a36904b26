"""numba kernels, each module named for what it computes. A kernel takes plain contiguous arrays
and scalars, never raises, and is called by a validating public function of the stage or part
module that uses it (docs/method.md, "Layout of the code")."""
