"""Data: channels and surfaces, the run format, CSV import, scenario catalogs, windows.

Owns everything between "runs on disk" and "arrays a model can learn from":
the 15 channels of Table 5.1 and their units, the surfaces of Table 5.2 and
the mu lookup of Table 5.8, the Parquet run format and its manifest, import
and validation of CarSim exports and logs, the thesis catalog (Tables
5.3-5.5), normalisation (eq. 5.1) and 10-sample windows.
"""

from .catalog import ALL_MANEUVERS, MANEUVERS, PLAIN_DRIVING, Catalog, CatalogError, Scenario
from .channels import CHANNEL_NAMES, CHANNELS, N_CHANNELS, from_si, to_si
from .run_folders import RunSet, read_runs, write_runs
from .run_metadata import RunFormatError, RunMetadata
from .runs import Run, read_run, write_run
from .surfaces import N_SURFACES, NOMINAL_MU, SURFACE_NAMES, MuToSurface, Surface, one_hot

__all__ = [
    "ALL_MANEUVERS", "CHANNELS", "CHANNEL_NAMES", "MANEUVERS", "NOMINAL_MU", "N_CHANNELS", "N_SURFACES", "PLAIN_DRIVING",
    "SURFACE_NAMES", "Catalog", "CatalogError", "MuToSurface", "Run", "RunFormatError",
    "RunMetadata", "RunSet", "Scenario", "Surface", "from_si", "one_hot", "read_run",
    "read_runs", "to_si", "write_run", "write_runs",
]
