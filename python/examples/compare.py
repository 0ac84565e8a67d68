"""Every strategy on one vehicle and cycle: fuel, SOC and the gap to DP.

    python python/examples/compare.py [VEHICLE] [CYCLE]

Prints a table; with matplotlib installed, also plots each strategy's SOC
trajectory to compare_soc.png.
"""

from __future__ import annotations

import sys

import hevopt

STRATEGIES = ["ool", "thermostat", "ecms", "aecms", "pmp", "dp", "convex"]


def main() -> None:
    vehicle = sys.argv[1] if len(sys.argv) > 1 else "p2"
    cycle = sys.argv[2] if len(sys.argv) > 2 else "wltc3b"
    results = {s: hevopt.run(vehicle, cycle, s) for s in STRATEGIES}
    best = results["dp"].corrected_fuel_g
    print(f"{vehicle} on {cycle}")
    print(f"{'strategy':<10}{'L/100 km':>10}{'ΔSOC':>10}{'vs DP':>9}{'time':>9}")
    for name, r in results.items():
        gap = 100.0 * (r.corrected_fuel_g / best - 1.0)
        print(
            f"{name:<10}{r.corrected_fuel_l_per_100km:>10.3f}{r.delta_soc:>+10.4f}"
            f"{gap:>+8.2f}%{r.runtime_s:>8.2f}s"
        )
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    fig, ax = plt.subplots(figsize=(9, 4))
    for name, r in results.items():
        ax.plot(r.trajectory["time_s"], r.trajectory["soc"], label=name, linewidth=1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("SOC")
    ax.set_title(f"{vehicle} on {cycle}")
    ax.legend()
    fig.tight_layout()
    fig.savefig("compare_soc.png", dpi=120)
    print("wrote compare_soc.png")


if __name__ == "__main__":
    main()
