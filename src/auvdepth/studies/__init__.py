"""Studies: the paper reproduced, verification on the linear and nonlinear vehicles,
robustness over uncertain coefficients (locally or on Dask), load rejection."""
