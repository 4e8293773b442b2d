"""Problem 1 with a realistic sensor: the plain fit against the robust, censoring-aware fit on the
samples the thesis's greedy strategy takes (a fixed design; the closed loop with the sensor is
studies/problem1_sensors.yaml). See ``docs/experiments.md``, "The sensor check".
"""

from __future__ import annotations

import numpy as np

__all__ = ["problem1_sensor_check"]


def problem1_sensor_check(cfg: dict, sensor: dict, *, seeds: int = 5, loss: str = "huber",
                          f_scale: float = 2.0, start_index: int = 0) -> dict:
    """Errors of the plain and the robust fit against Table 7.2's targets.

    Parameters
    ----------
    cfg : a resolved problem1 configuration.
    sensor : a sensor configuration (:func:`optsample.world.sensors.sensor_from_config`); its
        ``noise_std`` should be the study's ``measurement.noise_std`` (the fits assume that).
    seeds : sensor seeds.
    loss, f_scale : the robust fit's loss.

    Returns
    -------
    dict with ``n_samples``, per fit ``"plain"`` / ``"robust"``: ``within`` {param: share of seeds
    within its target}, ``all_within`` (share of seeds with every target met), ``max_abs_error``
    {param: largest |error| over seeds, relative for D and C0}, ``n_failed``.
    """
    from optsample.estimation import fit
    from optsample.experiments import problem1 as p1
    from optsample.world.sensors import sensor_from_config

    start = cfg["starts"][start_index]
    b, log = p1.simulate(cfg, "greedy", start, 0)
    model, truth_field = b["model"], b["truth"]
    q = np.asarray(log.q, dtype=float)
    agents = np.asarray(log.sample_agent)
    clean = np.asarray(truth_field.concentration(q[:, :2], q[:, 2]), dtype=float).reshape(-1)
    truth = p1._theta(cfg, "truth")
    theta0 = np.asarray(log.final_theta, dtype=float)
    sens = sensor_from_config(sensor)
    Ts = float(cfg["mission"]["Ts"])
    targets = cfg["targets"]
    rows = {"plain": [], "robust": []}
    failed = {"plain": 0, "robust": 0}
    for s in range(seeds):
        rng = np.random.default_rng([int(cfg["seed"]), 7919, s])
        y = np.empty_like(clean)
        cen = np.zeros(clean.size, dtype=bool)
        sat = np.zeros(clean.size, dtype=bool)
        for a in np.unique(agents):
            idx = np.flatnonzero(agents == a)
            idx = idx[np.argsort(q[idx, 2], kind="stable")]
            r = sens.read_series(clean[idx], rng, dt=Ts)
            y[idx], cen[idx], sat[idx] = r.values, r.censored, r.saturated
        kw = {"wind": b["wind"], "noise_std": b["noise_std"], "method": "levenberg-marquardt"}
        fits = {
            "plain": fit(model, q, y, theta0, **kw),
            # a censored reading holds the limit (the robust fit reads it as an upper bound)
            "robust": fit(model, q, np.where(cen, sens.detection_limit, y), theta0, loss=loss,
                          f_scale=f_scale, censored=cen if cen.any() else None,
                          saturated=sat if sat.any() else None, censored_mode="bound", **kw),
        }
        for name, e in fits.items():
            if not e.success:
                failed[name] += 1
            rows[name].append(p1._errors(np.asarray(e.theta), truth))
    out = {"n_samples": int(q.shape[0]), "start": list(start), "seeds": int(seeds), "loss": loss,
           "f_scale": float(f_scale)}
    for name, errs in rows.items():
        within = {k: float(np.mean([abs(e[k]) <= targets[k] for e in errs])) for k in targets}
        out[name] = {
            "within": within,
            "all_within": float(np.mean([all(abs(e[k]) <= targets[k] for k in targets) for e in errs])),
            "max_abs_error": {k: float(max(abs(e[k]) for e in errs)) for k in targets},
            "n_failed": failed[name],
        }
    return out
