"""Figures like the paper's Figs. 1-10, as PNG files with titles, axes and units."""

from __future__ import annotations

from pathlib import Path

from rtemu.errors import InputError
from rtemu.paper.data import LABELS, STRUCTURES, PaperData
from rtemu.report.plotting import pyplot, save_figure

#: The joint and trajectory the single-trace figures (Figs. 8-10) show, as the paper's
#: "sample" figures do; the first recorded case is used when this one is absent.
SAMPLE_CASE = ("slow", 2)




def fig_trajectory(data: PaperData, trajectory: str, path: Path, title: str) -> Path:
    """Desired and measured joint positions of one trajectory (Figs. 1 and 2)."""
    if trajectory not in data.tracks:
        raise InputError(f"trajectory: expected one of {sorted(data.tracks)}, found {trajectory!r}")
    rec = data.tracks[trajectory]
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for c, j in enumerate(rec.joints):
        line, = ax.plot(rec.t_s, rec.q_ref[:, c], lw=1.0, ls="--")
        ax.plot(rec.t_s, rec.q[:, c], lw=1.4, color=line.get_color(), label=f"joint {j}")
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint position (rad)")
    ax.grid(alpha=0.3)
    ax.legend(title="measured (solid), desired (dashed)", fontsize=8, title_fontsize=8)
    return save_figure(fig, path)


def fig_loss(data: PaperData, structure: str, path: Path, title: str) -> Path:
    """Cumulative loss of one structure, per joint, slow and fast side by side (Figs. 3-7)."""
    plt = pyplot()
    trajs = sorted({tr for tr, _ in data.cases}, key=lambda t: (t != "slow", t))
    fig, axes = plt.subplots(1, len(trajs), figsize=(5 * len(trajs), 4), squeeze=False)
    for ax, tr in zip(axes[0], trajs, strict=True):
        for t, j in data.cases:
            if t != tr:
                continue
            trace = data.trace(tr, j, structure)
            ax.plot(trace.t_s, trace.loss, label=f"joint {j}")
        ax.set_yscale("log")
        ax.set_title(f"{tr} trajectory")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("cumulative loss E (rad$^2$)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def _sample_case(data: PaperData) -> tuple[str, int]:
    return SAMPLE_CASE if SAMPLE_CASE in data.cases else data.cases[0]


def fig_marma_h(data: PaperData, path: Path, title: str) -> Path:
    """MARMA's forcing term h over time for every joint of the sample trajectory (Fig. 8)."""
    plt = pyplot()
    tr, _ = _sample_case(data)
    fig, ax = plt.subplots(figsize=(8, 4))
    for t, j in data.cases:
        if t == tr:
            trace = data.trace(t, j, "marma")
            ax.plot(trace.t_s, trace.param("h"), label=f"joint {j}")
    ax.set_title(f"{title} ({tr} trajectory)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("h (rad)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def fig_convergence(data: PaperData, structure: str, path: Path, title: str) -> Path:
    """Every parameter of one structure over time for the sample case (Figs. 9 and 10)."""
    plt = pyplot()
    tr, j = _sample_case(data)
    trace = data.trace(tr, j, structure)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, name in enumerate(trace.names):
        ax.plot(trace.t_s, trace.theta[:, k], lw=1.0, label=name, ls="-" if k < 10 else "--")
    ax.set_title(f"{title} (joint {j}, {tr} trajectory)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("parameter value (a: 1, b: rad/V, c: 1, h: rad)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=max(1, len(trace.names) // 8), loc="upper right")
    return save_figure(fig, path)


def paper_figures(data: PaperData, out_dir: Path) -> dict[str, Path]:
    """Write Figs. 1-10 into ``out_dir``; return ``{figure id: path}``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figs: dict[str, Path] = {}
    for n, tr, words in ((1, "slow", "Slow"), (2, "fast", "Fast")):
        if tr in data.tracks:
            figs[f"fig{n}"] = fig_trajectory(
                data, tr, out_dir / f"fig{n}_{tr}_trajectory.png",
                f"Fig. {n}: {words} trajectories (unloaded)",
            )
    for n, s in enumerate(STRUCTURES, start=3):
        figs[f"fig{n}"] = fig_loss(
            data, s, out_dir / f"fig{n}_{s}_loss.png", f"Fig. {n}: {LABELS[s]} cumulative loss"
        )
    figs["fig8"] = fig_marma_h(data, out_dir / "fig8_marma_h.png", "Fig. 8: MARMA h parameter")
    figs["fig9"] = fig_convergence(
        data, "arma", out_dir / "fig9_arma_convergence.png", "Fig. 9: ARMA convergence"
    )
    figs["fig10"] = fig_convergence(
        data, "varmax", out_dir / "fig10_varmax_convergence.png", "Fig. 10: VARMAX convergence"
    )
    return figs
