"""Total time spent per control step over time, network and ramps, per controller."""

from __future__ import annotations

from typing import Any

import pandas as pd

from rampnet.plots.style import (
    controller_colors,
    fitted_title,
    new_figure,
    over_seeds,
    plain_axis,
    seed_band,
)

__all__ = ["tts_per_step"]


def tts_per_step(ts: pd.DataFrame) -> Any:
    """Network TTS per step (vehicles in the network plus those waiting to be inserted) and,
    where the time series has each meter's ``ramp_time_veh_s``, the ramps' TTS per step (time on
    the queue edges plus waiting to enter there, summed over the meters), in veh·h per step.
    """
    network = ts[ts["element"] == "network"]
    meters = ts[ts["element"] == "meter"]
    has_ramps = "ramp_time_veh_s" in meters and meters["ramp_time_veh_s"].notna().any()
    fig, axes = new_figure(1, 2 if has_ramps else 1, sharex=False, width=6.5, height=3.6)
    colors = controller_colors(list(dict.fromkeys(network["controller"])))
    for controller, g in network.groupby("controller", sort=False):
        seed_band(axes[0, 0], g, "tts_veh_h", colors[controller], str(controller))
    axes[0, 0].set_title("network (incl. vehicles waiting to enter)", fontsize=10)
    if has_ramps:
        ramps = (meters.groupby(["controller", "seed", "t_end_s"], sort=False)["ramp_time_veh_s"]
                 .sum().div(3600.0).rename("ramp_tts_veh_h").reset_index())  # fmt: skip
        for controller, g in ramps.groupby("controller", sort=False):
            seed_band(axes[0, 1], g, "ramp_tts_veh_h", colors[controller], str(controller))
        axes[0, 1].set_title("metered ramps (queue edges and backlog)", fontsize=10)
    for ax in axes.flat:
        ax.set_xlabel("simulation time (min)", fontsize=8)
        ax.set_ylabel("TTS per step (veh·h)", fontsize=9)
        ax.set_ylim(bottom=0)
        plain_axis(ax)
    axes[0, 0].legend(fontsize=7)
    fitted_title(fig, f"total time spent per control step ({over_seeds(network)})")
    return fig
