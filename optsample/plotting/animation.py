"""Animations of a mission from its saved log (:func:`animate_mission`): the field (truth and
estimate side by side), the agents and their paths, log det of the FIM and the parameter errors.

The caller hands over the objects to draw (the experiment, or ``optsample animate``). A ``.gif``
needs only Pillow; an ``.mp4`` needs ffmpeg on the path.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from optsample.errors import ConfigError

__all__ = ["Animation", "animate_mission", "mission_logs"]


@dataclass(frozen=True)
class Animation:
    """What was written: the file, its frames, the writer and the log it shows."""

    path: Path
    n_frames: int
    writer: str
    log: str


def _writer(out: Path, fps: int):
    from matplotlib import animation

    suffix = out.suffix.lower()
    if suffix == ".gif":
        return animation.PillowWriter(fps=fps), "pillow"
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ConfigError(f"--out {str(out)!r}: an .mp4 needs ffmpeg on the path (not found); "
                              f"write a .gif instead")
        return animation.FFMpegWriter(fps=fps), "ffmpeg"
    raise ConfigError(f"--out must end in .gif or .mp4, got {str(out)!r}")


def animate_mission(arrays, *, model, truth_theta, truth_field, wind, extent, out, logdet_truth,
                    n_frames: int = 40, fps: int = 8, dpi: int = 80, grid: int = 61,
                    title: str = "") -> Animation:
    """Write an animation of one mission.

    Parameters
    ----------
    arrays : mapping of arrays
        A mission log (:meth:`~optsample.recorder.MissionLog.as_arrays`, or the loaded ``.npz``):
        ``t`` (m+1,) s, ``sensor_xy`` (m+1, n, 2) m, ``theta_hat`` (m, p), ``logdet_fim`` (m,).
    model : PlumeModel
        The model the mission fitted (its field at the current estimate is drawn).
    truth_theta : (p,) array
        True parameters (for the errors).
    truth_field : Field
        The true field (``concentration(xy, t)``).
    wind : (2,) array
        The model's known wind (m/s).
    extent : (x_min, x_max, y_min, y_max)
        The region (m).
    out : path
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg).
    logdet_truth : (m,) array
        log det of the scaled FIM at the truth of the samples up to each step (the design alone;
        :func:`optsample.experiments.problem1.logdet_curve`), drawn beside the mission's own.
    n_frames : int
        Frames, spread evenly over the mission's steps (at most one per step).
    fps, dpi, grid : int
        Frames per second, resolution, field grid points per axis.
    title : str

    Returns
    -------
    Animation
    """
    import matplotlib.pyplot as plt
    from matplotlib import animation

    if not (isinstance(n_frames, int) and n_frames >= 1):
        raise ConfigError(f"frames must be an integer >= 1, got {n_frames!r}")
    out = Path(out)
    writer, wname = _writer(out, int(fps))
    t = np.asarray(arrays["t"], dtype=float)
    sxy = np.asarray(arrays["sensor_xy"], dtype=float)
    th = np.asarray(arrays["theta_hat"], dtype=float)
    ld = np.asarray(arrays["logdet_fim"], dtype=float)
    m = th.shape[0]
    steps = np.unique(np.linspace(0, m - 1, min(n_frames, m)).round().astype(int))
    truth = np.asarray(truth_theta, dtype=float)
    names = [str(n) for n in arrays.get("param_names", model.param_names)]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(th - truth[None]) / np.abs(truth)[None]
    ld_truth = np.where(np.isfinite(logdet_truth), logdet_truth, np.nan)

    fields = _fields_at(model, truth_field, th, t, wind, extent, grid)
    fig = plt.figure(figsize=(9, 6.5))
    gs = fig.add_gridspec(2, 2, height_ratios=[1.3, 1.0])
    ax_t, ax_e = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1])
    ax_l, ax_r = fig.add_subplot(gs[1, 0]), fig.add_subplot(gs[1, 1])
    tt = t[:m] - t[0]
    ims, paths, dots = _field_axes((ax_t, ax_e), fields(int(steps[0])), extent, sxy.shape[1],
                                   truth, names)
    vl = _logdet_axes(ax_l, tt, ld, ld_truth, tt[steps[0]])
    vr = _error_axes(ax_r, tt, rel, names, tt[steps[0]])
    head = fig.suptitle(title)
    fig.tight_layout()

    def update(i):
        k = int(steps[i])
        c_true, c_est = fields(k)
        vmax = max(float(c_true.max()), 1e-12)
        for im, c in zip(ims, (c_true, c_est)):
            im.set_data(c)
            im.set_clim(0.0, vmax)
        for ps, dot in zip(paths, dots):
            for a, line in enumerate(ps):
                line.set_data(sxy[: k + 1, a, 0], sxy[: k + 1, a, 1])
            dot.set_data(sxy[k, :, 0], sxy[k, :, 1])
        vl.set_xdata([tt[k], tt[k]])
        vr.set_xdata([tt[k], tt[k]])
        head.set_text(f"{title}  t = {t[k]:.0f} s (step {k + 1}/{m})")
        return ims

    anim = animation.FuncAnimation(fig, update, frames=len(steps), blit=False)
    try:
        anim.save(str(out), writer=writer, dpi=dpi)
    finally:
        plt.close(fig)
    return Animation(path=out, n_frames=int(len(steps)), writer=wname, log="")


def _fields_at(model, truth_field, th: np.ndarray, t: np.ndarray, wind, extent, grid: int):
    """A function of the step ``k``: the true field and the model's at the estimate ``th[k]``
    at time ``t[k]`` (s), two (grid, grid) arrays over ``extent`` (zeros for an inadmissible
    estimate)."""
    x0, x1, y0, y1 = extent
    X, Y = np.meshgrid(np.linspace(x0, x1, grid), np.linspace(y0, y1, grid))
    XY = np.column_stack([X.ravel(), Y.ravel()])

    def fields(k: int) -> tuple[np.ndarray, np.ndarray]:
        tk = float(t[k])
        c_true = np.asarray(truth_field.concentration(XY, tk), dtype=float).reshape(X.shape)
        qk = np.column_stack([XY, np.full(len(XY), tk)])
        try:
            c_est = model.value(qk, th[k], wind).reshape(X.shape)
        except ConfigError:  # an inadmissible estimate: nothing to draw
            c_est = np.zeros_like(X)
        return c_true, c_est

    return fields


def _field_axes(axes, fields, extent, n_agents: int, truth: np.ndarray, names: list[str]):
    """The true and the estimated field (``fields``: two (grid, grid) arrays) on ``axes``, each
    with one empty path per agent and the agents' dots; the true source's cross on the
    estimate. Returns ``(images, paths, dots)``."""
    ims, paths, dots = [], [], []
    for ax, c, label in zip(axes, fields, ("truth", "estimate")):
        ims.append(ax.imshow(c, origin="lower", extent=extent, cmap="viridis", aspect="equal"))
        ax.set_title(label)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        paths.append([ax.plot([], [], lw=0.8, color="w")[0] for _ in range(n_agents)])
        dots.append(ax.plot([], [], "o", ms=4, color="r")[0])
    axes[1].plot([truth[names.index("x0")]] if "x0" in names else [], [truth[names.index("y0")]]
                 if "y0" in names else [], "x", color="w", ms=8)
    return ims, paths, dots


def _logdet_axes(ax, tt: np.ndarray, ld: np.ndarray, ld_truth: np.ndarray, t_first: float):
    """The mission's log det FIM and the one at the truth against time ``tt`` (s); returns the
    moving time marker."""
    ax.plot(tt, np.where(np.isfinite(ld), ld, np.nan), lw=1.0, label="at the estimate (mission)")
    ax.plot(tt, ld_truth, lw=1.0, ls="--", label="at the truth")
    fin = np.concatenate([ld[np.isfinite(ld)], ld_truth[np.isfinite(ld_truth)]])
    if fin.size:  # the curves start far below zero while the plume is unseen: show the end
        ax.set_ylim(max(float(fin.min()), float(fin.max()) - 150.0) - 5.0, float(fin.max()) + 5.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("log det FIM (scaled)")
    ax.legend(fontsize=7, loc="lower right")
    return ax.axvline(t_first, color="0.4", lw=0.8)


def _error_axes(ax, tt: np.ndarray, rel: np.ndarray, names: list[str], t_first: float):
    """The (m, p) relative errors of the estimates against time ``tt`` (s), log scale; returns
    the moving time marker."""
    from matplotlib.ticker import NullLocator

    for i, n in enumerate(names):
        ax.semilogy(tt, np.maximum(rel[:, i], 1e-8), lw=0.9, label=n)
    ax.yaxis.set_minor_locator(NullLocator())  # minor log ticks cost most of a frame's drawing
    ax.set_xlabel("time (s)")
    ax.set_ylabel("relative error")
    ax.legend(fontsize=7, ncol=4, loc="lower left")
    return ax.axvline(t_first, color="0.4", lw=0.8)


def mission_logs(results_dir) -> list[Path]:
    """The mission logs (``log_*.npz``) of a results folder, sorted by name."""
    d = Path(results_dir)
    if not d.is_dir():
        raise ConfigError(f"RESULTS_DIR {str(d)!r} is not a folder")
    return sorted(d.glob("log_*.npz"))
