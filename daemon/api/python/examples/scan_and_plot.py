#!/usr/bin/env python3
"""Starts goniod --sim, runs a planned scan of a bundled object from Python, follows it with a
progress bar, and saves the rank over the views and the fitted diffuse map with matplotlib.

    python3 daemon/api/python/examples/scan_and_plot.py [--goniod build/daemon/goniod] [--views 8] [--out scan-plots]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve()
REPO = HERE.parents[4]
sys.path.insert(0, str(HERE.parents[1]))  # gonio_client, without installing it

from gonio_client import Client  # noqa: E402

SPEC = """name = "python example"
[object]
mesh = "torus"
radius_mm = 120
[planner]
strategy = "planner"
seed = 1
[budget]
views = {views}
"""


def bar(done: int, total: int, eta_s: float, width: int = 40) -> str:
    filled = width * done // max(total, 1)
    return f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} views  ETA {eta_s:4.0f} s"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--goniod", default=str(REPO / "build" / "daemon" / "goniod"))
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--out", default="scan-plots")
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")  # files, no window
    import matplotlib.image
    import matplotlib.pyplot as plt

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gonio-example-") as state:
        goniod = subprocess.Popen(
            [args.goniod, "--sim", "--state-dir", state, "--api-port", "0", "--fit-atlas", "128", "--time-scale", "20",
             "--log-level", "warn"],
            stdout=subprocess.PIPE, text=True)
        try:
            print(goniod.stdout.readline().strip())  # "goniod: API on ... and <socket>": it serves
            c = Client(socket=Path(state) / "goniod.sock")
            scan = c.create_scan(SPEC.format(views=args.views))
            events = c.events()
            c.start(scan["id"])
            ranks = []
            for e in events:
                if e.type == "view" and e.data["scan"] == scan["id"]:
                    ranks.append(e.data["metrics"]["rank_fraction"])
                    print(bar(e.data["index"] + 1, e.data["total"], e.data["eta_s"]), end="", flush=True)
                if e.type == "scan" and e.data["id"] == scan["id"] and e.data["state"] in ("completed", "aborted",
                                                                                          "failed"):
                    print(f"\n{scan['id']} {e.data['state']}")
                    break

            fig, ax = plt.subplots(figsize=(6, 4))
            for r in range(len(ranks[0])):
                ax.plot(range(1, len(ranks) + 1), [100 * f[r] for f in ranks], marker="o", label=f"rank {r}")
            ax.set_xlabel("views")
            ax.set_ylabel("% of the object's points")
            ax.set_title("Rank over the views")
            ax.legend()
            fig.tight_layout()
            fig.savefig(out / "rank-over-views.png", dpi=120)

            diffuse = out / "diffuse-source.png"
            diffuse.write_bytes(c.fit_file(scan["id"], "diffuse.png"))
            fig, ax = plt.subplots(figsize=(5, 5))
            ax.imshow(matplotlib.image.imread(diffuse))
            ax.set_title("Fitted diffuse albedo on the atlas")
            ax.axis("off")
            fig.savefig(out / "diffuse.png", dpi=120)
            diffuse.unlink()
            print(f"wrote {out / 'rank-over-views.png'} and {out / 'diffuse.png'}")
        finally:
            goniod.terminate()
            goniod.wait(60)
    return 0


if __name__ == "__main__":
    sys.exit(main())
