#!/usr/bin/env python3
"""The front of `axisbench tune --search --front` (Debian's python3-matplotlib).

    scripts/plot_search_front.py SEARCH_DIR [--out OUT_DIR]

Reads the folder's search.json and front.json and writes front.png into OUT_DIR (default: the
folder): every feasible candidate's peak error after the torque step against its quiet-hold
command std (nominal rig) in grey, the front (no feasible candidate better on both) highlighted
and named as in front-plan.toml, the best-cost candidate (tune-plan.toml's first) marked.
"""

import argparse
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from plot_common import run, save  # noqa: E402


def load(folder, name):
    path = os.path.join(folder, name)
    if not os.path.exists(path):
        sys.exit(f"plot_search_front: no {name} in {folder}")
    with open(path) as f:
        return json.load(f)


def nominal(evaluation):
    n = evaluation["figures"][0]
    return 1e3 * n["peak_rad"], n["quiet_u_std_nm"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("folder")
    ap.add_argument("--out")
    args = ap.parse_args()
    search = load(args.folder, "search.json")
    front = load(args.folder, "front.json")
    feasible = [nominal(e) for e in search["evaluations"] if e["feasible"] and e["figures"]]
    fig, ax = plt.subplots(figsize=(7, 4.6))
    if feasible:
        ax.plot([p for p, _ in feasible], [s for _, s in feasible], "o", color="0.7", ms=3,
                label=f"feasible candidates ({len(feasible)})")
    pts = front["points"]
    ax.step([1e3 * p["peak_rad"] for p in pts], [p["quiet_u_std_nm"] for p in pts], "-o",
            where="post", color="tab:red", ms=5, lw=1.2, label=f"front ({len(pts)})")
    for p in pts:
        if p["name"]:
            ax.annotate(p["name"], (1e3 * p["peak_rad"], p["quiet_u_std_nm"]), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
    best = front.get("best_cost")
    if best:
        ax.plot([1e3 * best["peak_rad"]], [best["quiet_u_std_nm"]], "*", color="tab:blue", ms=14,
                mec="k", label=f"best cost J = {best['cost']:.3f}"
                + ("" if best["on_front"] else " (not on the front)"))
    ax.set_xlabel("peak true error after the 0.2 N m torque step (mrad), nominal rig")
    ax.set_ylabel("quiet-hold command std (N m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"tune --search --front: {front['controller']}, seed {search['seed']}, "
                 f"{front['evaluated']} candidates", fontsize=9)
    fig.tight_layout()
    save(fig, os.path.join(args.out or args.folder, "front.png"))


if __name__ == "__main__":
    run(main)
