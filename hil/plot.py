"""The figure of a HIL run: pressures against the reference, valve voltage, timing histograms."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.master.recorder import Result


def plot_run(result: Result, lateness: np.ndarray, path: Path, title: str = "") -> Path:
    """Write a three-panel PNG of ``result`` (columns of ``closed_loop`` with a rig slot).

    Parameters
    ----------
    result
        The recorded run (possibly partial).
    lateness
        Wake-up lateness of every paced step, in s (empty in lock-step).
    path
        The PNG to write.
    title
        What ran (bus, timing); the figure's title starts with "HIL run".
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 9), layout="constrained")
    timing = "real time" if len(lateness) else "lock-step"
    fig.suptitle(f"HIL run: {title or 'controller FMU against the rig over CAN'} ({timing})", fontsize=10)
    t = result["time"]
    ax = axes[0]
    if "input.p_ref" in result.columns:
        ax.plot(t, result["input.p_ref"] * 1e-6, "k--", lw=1, label="p_ref")
    ax.plot(t, result["plant.p_c"] * 1e-6, label="p_c (rig)")
    ax.plot(t, result["plant.p_o"] * 1e-6, label="p_o (rig)", alpha=0.7)
    ax.set_ylabel("pressure [MPa]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[1]
    ax.plot(t, result["controller.u_v"], color="tab:red")
    for level, text in ((U_ZERO, f"{U_ZERO:g} V: valve zero"), (10.0, "10 V: fully open")):
        ax.axhline(level, color="0.35", ls="-.", lw=1)
        ax.text(t[0] if len(t) else 0.0, level, f" {text}", va="bottom", fontsize=7, color="0.25")
    ax.set_ylim(-0.3, 11.0)
    ax.set_ylabel("valve voltage [V]")
    ax.set_xlabel("time [s]")
    ax.grid(True, alpha=0.3)
    ax = axes[2]
    delay = result["plant.loop_delay"] * 1e3 if "plant.loop_delay" in result.columns else np.zeros(0)
    delay = delay[np.isfinite(delay)]
    late = np.asarray(lateness) * 1e3
    if (delay.size and np.ptp(delay) > 0) or late.size:
        hi = max([1.0, *(np.percentile(x, 99.5) for x in (delay, late) if x.size)])
        bins = np.linspace(0.0, hi, 60)
        if delay.size:
            ax.hist(np.clip(delay, 0, hi), bins=bins, alpha=0.6, label="loop delay")
        if late.size:
            ax.hist(np.clip(late, 0, hi), bins=bins, alpha=0.6, label="wake-up lateness")
        ax.set_yscale("log")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "lock-step: no timing", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("loop delay and wake-up lateness [ms] (clipped at p99.5)")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
