"""Parameter sweeps: YAML -> grid of points -> one netCDF per point -> ``sweep.nc``.

``config`` reads and checks the sweep file, ``grid`` expands it into points
with stable identities, ``driver`` runs the points (serially or on a dask
cluster), resumes after a crash and combines the results.
"""

from .config import SweepConfig, load_sweep
from .driver import run_sweep

__all__ = ["SweepConfig", "load_sweep", "run_sweep"]
