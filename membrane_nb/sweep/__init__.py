"""Parameter sweeps: YAML -> grid of points -> one file per point (or a Zarr region) -> ``sweep.nc``.

``config`` reads and checks the sweep file, ``grid`` expands it into points
with stable identities, ``layout`` places each point (grid coordinates, the
groups of a grid over ``N``), ``driver`` runs the points (serially or on a dask
cluster) and resumes after a crash, ``combine`` streams the point files into
``sweep.nc`` and ``zarrstore`` writes ``sweep.zarr`` instead.
"""

from .combine import open_sweep, write_combined
from .config import SweepConfig, load_sweep
from .driver import run_sweep

__all__ = ["SweepConfig", "load_sweep", "open_sweep", "run_sweep", "write_combined"]
