"""The problem1 study's statistics over its runs and its printed summary
(:mod:`optsample.experiments.problem1` re-exports :func:`summary`).
"""

from __future__ import annotations

import numpy as np

from optsample.experiments.problem1_schema import PARAMS

__all__ = ["stats", "summary"]


def stats(records: list[dict], targets: dict) -> dict:
    """RMSE per parameter (over all runs, and over the converged ones) beside the RMS CRLB std
    (at the estimate and at the truth), the median absolute error, the bias, and the success
    rate (every parameter within its target)."""
    if not records:
        return {}
    est = np.array([[r["estimate"][k] for k in PARAMS] for r in records])
    tru = np.array([[r["truth"][k] for k in PARAMS] for r in records])
    std = np.array([[r["crlb_std"][k] for k in PARAMS] for r in records])
    std_t = np.array([[r["crlb_std_at_truth"][k] for k in PARAMS] for r in records])
    rmse = np.sqrt(np.mean((est - tru) ** 2, axis=0))
    with np.errstate(invalid="ignore"):
        mean_std = np.sqrt(np.mean(std ** 2, axis=0))
        mean_std_t = np.sqrt(np.mean(std_t ** 2, axis=0))
    conv = np.array([bool(r["converged"]) for r in records])
    rmse_conv = (np.sqrt(np.mean((est[conv] - tru[conv]) ** 2, axis=0)) if conv.any()
                 else np.full(len(PARAMS), np.nan))
    return {
        "n_runs": len(records),
        "rmse": dict(zip(PARAMS, rmse.tolist())),
        "rmse_converged": dict(zip(PARAMS, rmse_conv.tolist())),
        "median_abs_error": dict(zip(PARAMS, np.median(np.abs(est - tru), axis=0).tolist())),
        "crlb_std_rms": dict(zip(PARAMS, mean_std.tolist())),
        "crlb_std_at_truth_rms": dict(zip(PARAMS, mean_std_t.tolist())),
        "bias": dict(zip(PARAMS, np.mean(est - tru, axis=0).tolist())),
        "success_rate": float(np.mean([r["success"] for r in records])),
        "converged_rate": float(np.mean([r["converged"] for r in records])),
        "within_target_rate": {k: float(np.mean([r["within_target"][k] for r in records]))
                               for k in PARAMS},
        "median_wall_time_s": float(np.median([r["wall_time_s"] for r in records])),
    }


def summary(results: dict) -> str:
    """A short table: the first seed's greedy estimates per start against the truth and thesis,
    then the Monte-Carlo RMSE beside the CRLB std, and the baselines' RMSE."""
    lines = []
    truth = results["truth"]
    table = results["table72"]
    keys = [k for k in table if table[k] is not None]  # None: the first seed's run failed
    head = f"{'param':<6}{'truth':>12}" + "".join(f"{'(' + k + ')':>14}" for k in keys)
    lines.append("Table 7.2, greedy D-optimal, first seed")
    lines.append(head)
    for p in PARAMS:
        row = f"{p:<6}{truth[p]:>12.5g}" + "".join(
            f"{table[k]['estimate'][p]:>14.6g}" for k in keys)
        lines.append(row)
    lines.append("within target: " + ", ".join(
        f"({k}) {sum(table[k]['within_target'].values())}/{len(PARAMS)}" for k in keys))
    lines.append("")
    for k in results["monte_carlo"]:
        mc = results["monte_carlo"][k]
        if not mc.get("n_runs"):  # every greedy run of this start failed (or none ran)
            lines.append(f"Monte-Carlo start ({k}): no finished run ({mc.get('n_failed', 0)} failed)")
            continue
        lines.append(f"Monte-Carlo start ({k}): {mc['n_runs']} seeds, success "
                     f"{100 * mc['success_rate']:.0f}%, converged {100 * mc['converged_rate']:.0f}%")
        lines.append(f"  {'param':<6}{'RMSE':>12}{'RMSE conv.':>12}{'CRLB std':>12}" + "".join(
            f"{s + ' RMSE':>16}" for s in results["baselines"][k] if s != "greedy"))
        for p in PARAMS:
            row = (f"  {p:<6}{_fmt(mc['rmse'][p]):>12}{_fmt(mc['rmse_converged'][p]):>12}"
                   f"{_fmt(mc['crlb_std_rms'][p]):>12}")
            for s, st in results["baselines"][k].items():
                if s != "greedy":
                    row += f"{_fmt(st['rmse'][p]) if st.get('n_runs') else '-':>16}"
            lines.append(row)
        rates = ", ".join(f"{s} {100 * st['success_rate']:.0f}%"
                          for s, st in results["baselines"][k].items() if st.get("n_runs"))
        lines.append(f"  success rate on the baseline seeds: {rates}")
    return "\n".join(lines)


def _fmt(v) -> str:
    if v is None:
        return "nan"
    return f"{v:.4g}"
