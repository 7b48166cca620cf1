"""The study's published result tables, the single source of its figures in rampnet.

From *Coordinated Ramp Metering Control based on Scalable Nonlinear Traffic Dynamics Model
Discovery in a Large Network* (Wei, Zhou, Zhang, Kulkarni), section "Control Results of the
Proposed SINDYc-MPC Framework": one simulation run each on the authors' SUMO model of the
Glendale network, so no spread over seeds. The paper's tables shorten the names (``134E #1``,
``5N OR #2``); the keys here are the full names of the ``glendale`` scenario (``CA-134E #1``,
``I-5N OR #2``), which the paper's text uses too. Its ``Average`` rows are kept as printed; they
are the means of the rows above them, rounded. The paper publishes no TTS or throughput.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

__all__ = [
    "FLOW_GAIN_VEH_H",
    "GREEN_SHARE_PCT",
    "OCC_DEV_PCT",
    "STUDY_CONTROLLERS",
    "STUDY_SCENARIO",
    "StudyTable",
    "study_controller",
]

#: The rampnet scenario the study's figures belong to.
STUDY_SCENARIO = "glendale"

#: rampnet controller label -> the study's name for it. Variants (``alinea+q``, ``fixed:600``)
#: are not the study's controllers; ``sindyc-mpc`` is the paper's "Proposed" column.
STUDY_CONTROLLERS: dict[str, str] = {
    "none": "No Control",
    "alinea": "ALINEA",
    "pi-alinea": "PI-ALINEA",
    "dmd-mpc": "DMD-MPC",
    "sindyc-mpc": "SINDYc-MPC",
}


@dataclass(frozen=True)
class StudyTable:
    """One of the paper's result tables.

    Attributes
    ----------
    label : str
        The table's LaTeX label in the paper.
    caption : str
        The paper's caption.
    unit : str
        Unit of every value.
    values : mapping of str to mapping of str to float
        Study controller label (a key of :data:`STUDY_CONTROLLERS`) -> station or meter name ->
        value.
    average : mapping of str to float
        The table's printed ``Average`` row, per study controller label.
    """

    label: str
    caption: str
    unit: str
    values: Mapping[str, Mapping[str, float]]
    average: Mapping[str, float]


def _columns(
    rows: Mapping[str, tuple[float, ...]], controllers: tuple[str, ...]
) -> dict[str, dict[str, float]]:
    """Turn the paper's rows (one value per controller) into columns per controller."""
    return {c: {name: row[i] for name, row in rows.items()} for i, c in enumerate(controllers)}


_WITH_NONE = ("none", "alinea", "pi-alinea", "dmd-mpc", "sindyc-mpc")
_METERING = ("alinea", "pi-alinea", "dmd-mpc", "sindyc-mpc")

#: Table ``Occu_table``: mean |occupancy − 15 %| per station (%).
OCC_DEV_PCT = StudyTable(
    label="Occu_table",
    caption="Average Deviation from Desired Occupancy (%) Observed at each Sensor",
    unit="%",
    values=_columns(
        {
            "CA-134E #1": (18.37, 5.1, 6.38, 7.05, 5.73),
            "CA-134E #2": (54.25, 10.69, 14.11, 16.95, 8.75),
            "CA-134E #3": (20.85, 8.28, 7.23, 4.86, 6.03),
            "I-5N #1": (10.47, 6.66, 6.69, 6.72, 6.67),
            "I-5N #2": (11.81, 5.16, 5.56, 5.49, 5.88),
            "CA-2S #1": (25.54, 11.65, 13.63, 11.23, 10.21),
            "CA-2S #2": (20.08, 16.79, 18.83, 16.88, 15.26),
            "CA-2S #3": (3.71, 2.13, 2.85, 2.47, 1.57),
        },
        _WITH_NONE,
    ),
    average=dict(zip(_WITH_NONE, (20.64, 8.31, 9.41, 8.96, 7.51), strict=True)),
)

#: Table ``Flow_table``: mean flow gain over no control per station (veh/h).
FLOW_GAIN_VEH_H = StudyTable(
    label="Flow_table",
    caption="Average Traffic Flow Improvement (vph) Compared with No Control at each Sensor",
    unit="veh/h",
    values=_columns(
        {
            "CA-134E #1": (3000, 2638, 2844, 3157),
            "CA-134E #2": (3289, 2876, 3175, 3526),
            "CA-134E #3": (3519, 2959, 3374, 3883),
            "I-5N #1": (798, 791, 779, 821),
            "I-5N #2": (1627, 1665, 1601, 1730),
            "CA-2S #1": (1134, 758, 1068, 1382),
            "CA-2S #2": (537, 245, 559, 797),
            "CA-2S #3": (447, 209, 516, 694),
        },
        _METERING,
    ),
    average=dict(zip(_METERING, (1794, 1518, 1740, 1999), strict=True)),
)

#: Table ``average_ramp_rate``: mean green share per metered on-ramp (%).
GREEN_SHARE_PCT = StudyTable(
    label="average_ramp_rate",
    caption="Average Green Percentage at each Metered On-Ramp",
    unit="%",
    values=_columns(
        {
            "CA-134E OR #1": (96.8, 81.0, 97.6, 93.2),
            "CA-134E OR #2": (17.7, 19.3, 23.1, 23.5),
            "CA-134E OR #3": (38.4, 23.6, 58.2, 55.8),
            "I-5N OR #2": (19.2, 20.7, 12.1, 25.7),
            "CA-2S OR #1": (18.9, 17.9, 14.1, 24.9),
            "CA-2S OR #2": (11.1, 11.1, 11.1, 12.3),
        },
        _METERING,
    ),
    average=dict(zip(_METERING, (33.7, 28.9, 36.0, 39.2), strict=True)),
)


def study_controller(label: str) -> str | None:
    """The study's controller a rampnet controller label stands for, if any.

    Parameters
    ----------
    label : str
        A ``controller`` value of the result files (``alinea``, ``sindyc-mpc:model.json``, …).

    Returns
    -------
    str or None
        A key of :data:`STUDY_CONTROLLERS`, or None for a controller the study did not run (a
        queue-override variant, ``fixed``, ``fl-alinea``).
    """
    if label.endswith("+q"):
        return None
    name = label.partition(":")[0]
    return name if name in STUDY_CONTROLLERS else None
