"""Tune all eight controllers on the paper scenario with the same budget and write the
built-in scenario ``paper-tuned`` (docs/comparison.md).

    python tools/tune_paper.py [--trials 60] [--draws 8] [--out results/tune-paper]

Runs ``ftcarm tune paper --controller C --trials T --draws D`` for every registered
controller (resumable: each study lives in OUT/C), then writes
``src/ftcarm/scenarios/paper-tuned.toml``: the paper scenario with every controller's
``tuned.toml`` table, and a header that says how it was made.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

from ftcarm import components
from ftcarm.config.scenario import scenario_text

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / "src" / "ftcarm" / "scenarios" / "paper-tuned.toml"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--out", default="results/tune-paper")
    args = ap.parse_args()
    tables = []
    for c in components.CONTROLLERS:
        out = Path(args.out) / c
        budget = ["--trials", str(args.trials), "--draws", str(args.draws)]
        cmd = [sys.executable, "-m", "ftcarm", "tune", "paper", "--controller", c, *budget,
               "--out", str(out), "-q"]  # fmt: skip
        print("+", " ".join(cmd[2:]), flush=True)
        subprocess.run(cmd, check=True)
        text = (out / "tuned.toml").read_text(encoding="utf-8")
        tables.append(
            "\n".join(line for line in text.splitlines() if not line.startswith("# wrote"))
        )
    paper = scenario_text("paper")
    head, _, _ = paper.partition("[controllers.smc]")
    head = re.sub(r'(?m)^name = "paper"', 'name = "paper-tuned"', head, count=1)
    about = 'description = "The paper scenario; every controller tuned by ftcarm tune, one budget"'
    head = re.sub(r"(?m)^description = .*$", about, head, count=1)
    banner = (f"# Written by tools/tune_paper.py --trials {args.trials} --draws {args.draws}: the "
              "paper scenario with\n# every registered controller's gains tuned by `ftcarm tune "
              "paper` with the same budget\n# (docs/comparison.md). Do not edit by hand: rerun "
              "the tool.\n")  # fmt: skip
    TARGET.write_text(banner + head + "\n\n".join(tables) + "\n", encoding="utf-8")
    print(f"# wrote {TARGET.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
