"""The results folder every run command writes and the report reads.

``summary.csv``, ``stations.csv``, ``meters.csv``, ``timeseries.parquet``, ``tables.md``, the PNG
plots (:mod:`rampnet.results.folder`), one ``runs/<label>_seed<k>.json`` per finished run
(:mod:`rampnet.results.run_records`, so a batch resumes) and the study's published figures the
tables compare with (:mod:`rampnet.results.study_figures`).
"""

from rampnet.results.folder import save_run_trajectory, write_results
from rampnet.results.frames import meters_frame, stations_frame, summary_frame, timeseries_frame
from rampnet.results.run_records import read_run, write_run
from rampnet.results.tables import comparison_tables, paired_ci
from rampnet.results.versions import software_versions

__all__ = [
    "comparison_tables",
    "meters_frame",
    "paired_ci",
    "read_run",
    "save_run_trajectory",
    "software_versions",
    "stations_frame",
    "summary_frame",
    "timeseries_frame",
    "write_results",
    "write_run",
]
