"""The design loop in Python: load the paper's example, move an obstacle,
re-synthesize and verify the sets, simulate from the three starts and save
the figures.

    pip install ./mpcbf-py
    python mpcbf-py/examples/design_loop.py --out design-loop

It exits non-zero if a run from a certified start leaves the safe set, so
CI runs it as a test of the whole loop.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import mpcbf

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="design-loop", help="where the figures go")
    args = ap.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    # 1. The paper's example, as committed: its certificate verifies.
    base = mpcbf.load(ROOT / "specs" / "linear2d.mpcbf")
    print(base.summary)

    # 2. Move the second obstacle closer to the start below it and make it
    #    larger; the committed certificate no longer matches, so the sets
    #    are synthesized (and verified) anew.
    text = base.path.read_text()
    text = text.replace("(x - 0.3)^2 + (y + 0.3)^2 >= r_obstacle_2^2", "(x - 0.35)^2 + (y + 0.35)^2 >= 0.25^2")
    spec = mpcbf.loads(text, name="linear2d-moved.mpcbf")
    compiled = spec.synthesize(progress=True)
    for s in compiled.sets:
        lam = "none" if s.contraction is None else f"{s.contraction[0]:.4f}"
        print(f"  set {s.name:8s} center {s.center}, volume {s.volume:.4f}, contraction λ = {lam}")

    # 3. Closed loops from the three starts, on the certified model.
    worst = 0
    runs = []
    for name in ("start_a", "start_b", "start_c"):
        run = compiled.simulate(scenario=name)
        runs.append(run)
        certified = int(run.certified.sum())
        print(
            f"  {name}: {run.violations} violations, goal reached at step {run.goal_reached_at}, "
            f"{certified}/{len(run.status)} certified steps, least margin {run.margin.min():.2e}"
        )
        # A violation under a certified input would break the theorem.
        worst = max(worst, int(((run.margin < 0) & run.certified).sum()))

    # 4. The figures: the project's phase plane (SVG) and a matplotlib plot.
    (out / "phase.svg").write_text(compiled.phase_svg(runs, "linear2d, obstacle moved"))
    runs[0].plot(out / "start_a.png")
    print(f"wrote {out / 'phase.svg'} and {out / 'start_a.png'}")
    return 1 if worst else 0


if __name__ == "__main__":
    sys.exit(main())
