"""The run report's pictures: worst-cycle Gantt, response times, bus load, joints (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rtemu.report.html_data import RunData, WorstCycle, bus_load_series
from rtemu.report.plotting import pyplot, save_figure


def plot_gantt(run: RunData, wc: WorstCycle, path: Path) -> Path:
    """Timeline of the worst cycle: one row per processor and one per bus, the culprit in red."""
    plt = pyplot()
    jobs = run.jobs
    lo, hi = wc.start_ns, wc.end_ns
    sel = (jobs.finish_ns >= lo) & (jobs.start_ns <= hi) & (jobs.finish_ns >= 0)
    nodes = sorted(set(run.nodes) | set(jobs.node.tolist()))
    frames = [s for s in run.bus_frames if s.end_ns >= lo and s.start_ns <= hi]
    bus_tracks = sorted({s.track for s in frames}) or ["bus"]
    rows = nodes + bus_tracks
    fig, ax = plt.subplots(figsize=(10, 0.6 * len(rows) + 1.8))
    us = lambda t: (t - lo) / 1e3  # noqa: E731 - microseconds from the cycle start
    def is_culprit(track: str, a: int, b: int) -> bool:
        c = wc.culprit
        return c is not None and c.track == track and c.start_ns == a and c.end_ns == b
    for k in np.flatnonzero(sel):
        y = rows.index(str(jobs.node[k]))
        a, b = int(jobs.start_ns[k]), int(jobs.finish_ns[k])
        own = int(jobs.cycle[k]) == wc.cycle
        color = "tab:red" if is_culprit(str(jobs.node[k]), a, b) else (
            "tab:blue" if own else "0.7")
        ax.barh(y, us(b) - us(a), left=us(a), height=0.6, color=color, edgecolor="k", lw=0.4)
        if (b - a) > (hi - lo) / 30:
            label = str(jobs.task[k])
            if jobs.joint[k] >= 0 and f"{jobs.joint[k]}" not in label:
                label += f" j{jobs.joint[k]}"
            ax.text(us(a) + (us(b) - us(a)) / 2, y, label, ha="center", va="center",
                    fontsize=7, color="w" if own else "k", clip_on=True)
    min_w = (hi - lo) / 1e3 / 150  # keep one-word frames visible at any zoom
    for s in sorted(frames, key=lambda f: is_culprit(f.track, f.start_ns, f.end_ns)):
        y = rows.index(s.track)
        hot = is_culprit(s.track, s.start_ns, s.end_ns)
        ax.barh(y, max(us(s.end_ns) - us(s.start_ns), min_w), left=us(s.start_ns), height=0.6,
                color="tab:red" if hot else "tab:green", edgecolor="k", lw=0.3,
                zorder=3 if hot else 2)
        if hot:
            ax.annotate(s.label, (us(s.end_ns), y - 0.3), xytext=(0, 4),
                        textcoords="offset points", ha="center", va="bottom", fontsize=8,
                        color="tab:red")
    ax.axvline(us(wc.deadline_ns), color="tab:red", ls="--", lw=1.2, label="deadline")
    ax.axvline(0, color="k", ls=":", lw=1.0, label="release")
    ax.set_yticks(range(len(rows)), rows)
    ax.invert_yaxis()
    ax.set_xlim(us(lo) - (hi - lo) / 1e3 * 0.02, us(hi))
    ax.set_xlabel(f"time from the start of cycle {wc.cycle} (us)")
    red = "what made it late" if wc.miss is not None else "the latest arrival"
    ax.set_title(f"Worst cycle {wc.cycle}: blue = this cycle's jobs, grey = other cycles, "
                 f"green = bus frames, red = {red}", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    return save_figure(fig, path)


def plot_response(run: RunData, path: Path) -> Path:
    """Response time (release to finish) distribution of every task, with the period marked."""
    plt = pyplot()
    from rtemu.report._stream import percentiles

    keys = sorted(k for k, counts in run.responses.items() if counts)
    stats = []
    for n, t in keys:
        lo, q1, med, q3, hi = (v / 1e3 for v in percentiles(run.responses[(n, t)],
                                                            [0, 25, 50, 75, 100]))
        stats.append({"label": f"{n}: {t}", "med": med, "q1": q1, "q3": q3, "whislo": lo,
                      "whishi": hi, "fliers": []})
    fig, ax = plt.subplots(figsize=(10, 0.45 * len(keys) + 1.6))
    if keys:  # the box statistics from the response counts (no per-job array is kept)
        ax.bxp(stats, orientation="horizontal", widths=0.6)
    ax.axvline(run.period_ns / 1e3, color="tab:red", ls="--", lw=1.0, label="period")
    ax.invert_yaxis()
    ax.set_xlabel("response time, release to finish (us)")
    ax.set_title("Response-time distribution per task (box: quartiles, whiskers: min/max)")
    ax.legend(fontsize=8)
    ax.grid(axis="x", alpha=0.3)
    return save_figure(fig, path)


def plot_bus_load(run: RunData, path: Path) -> Path:
    """Bus busy fraction per sampling period over the run."""
    plt = pyplot()
    t, load = bus_load_series(run)
    fig, ax = plt.subplots(figsize=(10, 3.2))
    if t.size:
        ax.plot(t, 100 * load, lw=0.8, drawstyle="steps-post")
    else:
        ax.text(0.5, 0.5, "no bus frames in trace.json", ha="center", transform=ax.transAxes)
    ax.set_xlabel("emulated time (s)")
    ax.set_ylabel("bus load (% of period)")
    per = max(1, run.load_bin_ns // run.period_ns) if run.load_bin_ns else 1
    ax.set_title(f"Bus load per {run.period_ns / 1e6:g} ms period"
                 + (f" (mean of every {per} periods)" if per > 1 else ""))
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_joints(run: RunData, path: Path) -> Path:
    """RMS tracking error and final identification loss per joint (from summary.json)."""
    plt = pyplot()
    joints = run.summary.get("joints", {})
    names = sorted(joints, key=lambda j: (not str(j).isdigit(), int(j) if str(j).isdigit() else 0,
                                          str(j)))

    def value(j: str, key: str) -> float:
        v = joints[j].get(key)
        return float(v) if isinstance(v, (int, float)) else np.nan  # 0 is a value, None is not

    err = [value(j, "rms_tracking_error_rad") for j in names]
    loss = [value(j, "final_loss") for j in names]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.4))
    # "VARMAX(na=2, ...)" -> "VARMAX": the full structure is in the table above the plot
    labels = [f"joint {j}\n{str(joints[j].get('structure', '')).split('(')[0]}" for j in names]
    a1.bar(labels, err, color="tab:blue")
    a1.set_ylabel("RMS tracking error (rad)")
    a1.set_title("Tracking error per joint")
    a2.bar(labels, loss, color="tab:orange")
    a2.set_ylabel("final cumulative loss (rad$^2$)")
    if all(v > 0 for v in loss if np.isfinite(v)) and any(np.isfinite(loss)):
        a2.set_yscale("log")
    a2.set_title("Identification loss per joint")
    for ax in (a1, a2):
        ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)
