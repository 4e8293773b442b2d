"""The scripts in examples/: each runs and prints what it claims."""

from __future__ import annotations

import os
import re
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from optsample.codegen import find_compiler, generate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
README = EXAMPLES.parent / "README.md"


def _run(args, cwd, timeout=300) -> str:
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_custom_model(tmp_path):
    """Oracle: the truth the script draws its data from, and the CRLB (6.3): each estimate is
    within 4 of its printed standard deviations of the truth, and the fit converged."""
    out = _run([sys.executable, str(EXAMPLES / "custom_model.py")], tmp_path)
    assert "converged: True" in out
    rows = re.findall(r"^(\w+) = (\S+) \+- (\S+) \(truth (\S+)\)$", out, re.M)
    assert [r[0] for r in rows] == ["K", "lam", "A", "x0", "y0"]
    for name, est, std, true in rows:
        assert float(std) > 0, name
        assert abs(float(est) - float(true)) <= 4 * float(std), name
    assert re.search(r"log det FIM at the truth: -?\d+\.\d\d", out)


def _code(text: str) -> str:
    """The lines of a script without its module docstring, blank lines at either end stripped."""
    if text.lstrip().startswith('"""'):
        text = text.split('"""', 2)[2]
    return text.strip("\n")


def test_readme_closed_loop_is_the_example():
    """Oracle: property of the tree: the README's closed-loop block is examples/closed_loop.py's
    code line for line, so the test below runs what the README shows."""
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    script = _code((EXAMPLES / "closed_loop.py").read_text(encoding="utf-8"))
    assert script in [b.strip("\n") for b in blocks], "README's closed-loop block differs from the script"


def test_closed_loop(capsys):
    """Oracle: the Cramér-Rao bound (6.3) at the truth of the samples the mission took, computed
    here with ``fisher_information`` (an independent call, not the loop's own FIM): every final
    estimate is within 4 of its standard deviations of the truth (a 4-sigma band: a false failure
    has probability below 1e-4 per parameter for a fit this close to linear); the log holds one
    sample per agent and step."""
    import optsample

    env = runpy.run_path(str(EXAMPLES / "closed_loop.py"), run_name="__main__")
    log, truth, model = env["log"], env["truth"], env["model"]
    assert log.y.shape == (4 * 150,) and log.theta_hat.shape == (150, 7)
    F = optsample.fisher_information(model, log.q, truth, noise_std=0.1, wind=[0.0, 0.0])
    std = np.sqrt(np.diag(optsample.crlb(F)))
    np.testing.assert_array_less(np.abs(log.theta_hat[-1] - truth), 4 * std)
    out = capsys.readouterr().out
    assert "600 samples" in out and out.count("estimate") == 7


def test_static_design(tmp_path):
    """Oracles: the Kiefer-Wolfowitz theorem (gap < 1e-6, max sensitivity = p = 7); six distinct
    sensors; the exact design's log det at least its rounded start's and above the hand-made
    hexagon's (the exchange maximises the same criterion over a candidate set the hexagon's
    positions are close to)."""
    out = _run([sys.executable, str(EXAMPLES / "static_design.py")], tmp_path)
    gap = float(re.search(r"equivalence gap (\S+) ", out).group(1))
    assert gap < 1e-6
    assert "p = 7" in out
    sensors = re.findall(r"^sensor \d: \((\S+), (\S+)\)$", out, re.M)
    assert len(sensors) == 6 and len(set(sensors)) == 6
    m = re.search(r"log det FIM \(design\): (\S+) \(rounded start (\S+),", out)
    design, start = float(m.group(1)), float(m.group(2))
    hexagon = float(re.search(r"log det FIM \(hexagon of radius 15 m\): (\S+)", out).group(1))
    assert design >= start and design > hexagon


@pytest.mark.slow
def test_custom_study(tmp_path):
    """Oracles: the files the study runner writes (config.yaml first, results.json last), and
    Problem 1's targets (0.5 m in x0, y0, 2 s in t0) on the printed estimates."""
    out = _run([sys.executable, str(EXAMPLES / "custom_study.py"), str(tmp_path / "out")], tmp_path)
    assert "study 'my_problem1' (kind problem1), 400 steps" in out
    assert "missions: 1" in out
    assert (tmp_path / "out" / "results" / "config.yaml").exists()
    assert (tmp_path / "out" / "results" / "results.json").exists()
    est = {k: (float(a), float(b)) for k, a, b in
           re.findall(r"^(\w+): estimate (\S+), truth (\S+)$", out, re.M)}
    assert abs(est["x0"][0] - est["x0"][1]) < 0.5 and abs(est["y0"][0] - est["y0"][1]) < 0.5
    assert abs(est["t0"][0] - est["t0"][1]) < 2.0
    assert "every parameter within its target: True" in out


@pytest.mark.slow  # compiling the generated library takes ~10 s
@pytest.mark.skipif(find_compiler("gcc") is None, reason="no C compiler: gcc is not on PATH")
def test_c_gauss_newton_step(tmp_path):
    """Oracle: the truth of the noise-free samples the C program makes: Levenberg-Marquardt over
    the exported osm_gn_step ends within 1e-6 (relative) of Table 7.1's values, the cost falls at
    every printed (accepted) step, and the build is as the program's comment says."""
    gen = tmp_path / "gen"
    generate(gen, batch_size=64, include_rhc=False)
    exe = tmp_path / "gn_step"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-I", str(gen), str(EXAMPLES / "gn_step.c"),
                    str(gen / "optsample_gen.c"), "-lm", "-o", str(exe)], check=True,
                   capture_output=True, text=True)
    out = _run([str(exe)], tmp_path, timeout=60)
    costs = [float(c) for c in re.findall(r"cost = (\S+)", out)]
    assert len(costs) >= 2 and all(b < a for a, b in zip(costs, costs[1:]))
    got = dict(re.findall(r"^(\w+) = (\S+)$", out, re.M))
    truth = dict(zip(("Dxx", "Dyy", "Dxy", "C0", "x0", "y0", "t0"),
                     (0.07, 0.07, -0.01, 5.0e6, 80.0, 80.0, 30.0)))
    np.testing.assert_allclose([float(got[k]) for k in truth], list(truth.values()), rtol=1e-6)
