"""A study of your own: a YAML file, loaded and run from Python.

The YAML names an experiment (``kind``) and overrides the keys it changes; every other key keeps
the experiment's default (``optsample check FILE`` lists problems; unknown keys are errors). Here:
Problem 1's greedy D-optimal formation in a smaller region, from one start, one seed, no
baselines.
Run: python examples/custom_study.py [OUT_DIR]
"""

import sys
import tempfile
from pathlib import Path

from optsample.study import load_study, run_study

STUDY = """\
kind: problem1
name: my_problem1
seed: 3
region: {x_min: 40.0, y_min: 40.0, x_max: 120.0, y_max: 120.0}   # a smaller search area, m
starts: [[60.0, 60.0]]           # the formation's virtual centre at the start, m
sweep: {lane_spacing: 20.0}      # closer lanes of the search (lawnmower) before the fit is trusted
mission: {steps: 400}            # 400 samples per agent, one per second
monte_carlo: {seeds: 1}
baselines: {static: false, lawnmower: false}
output: {figures: false, logs: false}
"""

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
out.mkdir(parents=True, exist_ok=True)
(out / "my_study.yaml").write_text(STUDY)
study = load_study(str(out / "my_study.yaml"))
print(f"study {study.name!r} (kind {study.kind}), {study.config['mission']['steps']} steps")
results = run_study(study, out / "results", workers=1)
run = results["runs"][0]
print(f"missions: {results['n_missions']}")
for name in ("x0", "y0", "t0"):
    print(f"{name}: estimate {run['estimate'][name]:.3f}, truth {run['truth'][name]:g}")
print(f"every parameter within its target: {run['success']}")
print(f"wrote {out / 'results' / 'results.json'}")
