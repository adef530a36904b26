"""`vdbmold batch`: many designs, in local processes or on a Dask cluster."""
