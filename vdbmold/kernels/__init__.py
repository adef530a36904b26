"""numba kernels. Each takes plain contiguous arrays and scalars, never raises, and is wrapped
by a validating public function in the stage module of the same name."""
