"""The single self-contained HTML report of one run directory (PNG images written beside it)."""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from pathlib import Path

from rtemu.report.html_data import RunData, load_run, worst_cycle

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:24px auto;
max-width:1100px;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:0.2em}h2{margin-top:1.6em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;margin:0.6em 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:left}
td.n{text-align:right;font-variant-numeric:tabular-nums}th{background:#f2f2f2}
.verdict{padding:12px 16px;border-radius:6px;font-size:1.2em;margin:1em 0}
.meets{background:#e6f4ea;border:1px solid #34a853}
.misses{background:#fce8e6;border:1px solid #d93025}
.none{background:#eeeeee;border:1px solid #777}
.warn{background:#fff4e5;border:1px solid #f9ab00;padding:8px 12px;border-radius:6px}
img{max-width:100%;border:1px solid #eee}.muted{color:#666;font-size:0.9em}
"""


def _e(value: object) -> str:
    return html.escape("" if value is None else str(value))


def _num(value: object, scale: float = 1.0, fmt: str = "{:.1f}") -> str:
    if value is None or isinstance(value, bool):
        return ""
    try:
        return fmt.format(float(value) / scale)
    except (TypeError, ValueError):
        return _e(value)


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool]) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(
            f"<td class='n'>{c}</td>" if n else f"<td>{c}</td>"
            for c, n in zip(r, numeric, strict=True)
        ) + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f"<p><img alt='{_e(alt)}' src='data:image/png;base64,{data}'></p>"


def _verdict(run: RunData) -> str:
    from rtemu.report.tables import run_state_text, summary_verdict

    s = run.summary
    verdict = summary_verdict(s)
    if verdict is None:
        # a summary without a verdict (a run that never finished) is never drawn as a pass
        out = [f"<div class='verdict none'><b>No verdict</b>: {_e(run_state_text(s))}. "
               f"{_e(run.miss_count)} deadline miss(es) logged so far."]
    else:
        cls = "meets" if verdict == "meets" else "misses"
        words = "meets its deadlines" if verdict == "meets" else "misses deadlines"
        scope = "" if s.get("complete") is True else (
            f" (the verdict covers only the first {_e(s.get('verdict_cycles'))} of "
            f"{_e(s.get('cycles_planned'))} planned cycles)")
        out = [f"<div class='verdict {cls}'><b>Verdict: {_e(verdict)}</b>: the run {words}; "
               f"{_e(s.get('misses', run.miss_count))} deadline miss(es) in "
               f"{_e(s.get('cycles'))} cycles ({_num(s.get('emulated_s'), fmt='{:.3f}')} s "
               f"emulated){scope}."]
    worst = max((m.get("lateness_ns") or 0 for m in run.misses), default=0)
    if worst:
        out.append(f" Worst lateness {worst / 1e3:.1f} us.")
    chain, deadline = s.get("worst_chain_ns"), s.get("deadline_ns", run.period_ns)
    if isinstance(chain, (int, float)) and isinstance(deadline, (int, float)):
        margin = (deadline - chain) / 1e3
        out.append(f" Worst sampling-to-voltage chain {chain / 1e3:.1f} us against a "
                   f"{deadline / 1e3:g} us deadline ("
                   + (f"{margin:.1f} us to spare" if margin >= 0 else f"{-margin:.1f} us over")
                   + ").")
    out.append("</div>")
    if s.get("complete") is not True:
        out.append(f"<p class='warn'>This run is <b>incomplete</b> ({_e(run_state_text(s))}): "
                   "the figures cover only what was logged.</p>")
    meta = [("scenario", s.get("scenario")), ("seed", s.get("seed")),
            ("period", f"{run.period_ns / 1e3:g} us"),
            ("wall time", _num(s.get("wall_s"), fmt="{:.2f} s"))]
    out.append("<p class='muted'>" + " · ".join(f"{k}: {_e(v)}" for k, v in meta) + "</p>")
    return "".join(out)


def _nodes_table(run: RunData) -> str:
    rows = []
    for name, node in run.summary.get("nodes", {}).items():
        tasks = node.get("tasks", {}) or {"": {}}
        for i, (task, t) in enumerate(tasks.items()):
            first = i == 0
            rows.append([
                _e(name) if first else "", _e(node.get("processor")) if first else "",
                _num(node.get("utilization_mean"), 0.01) + " %" if first else "",
                _num(node.get("utilization_max"), 0.01) + " %" if first else "",
                _e(task), _num(t.get("worst_response_ns"), 1e3),
                _num(t.get("mean_response_ns"), 1e3),
                _e(t.get("misses", "")),
            ])
    return _table(["node", "processor", "util. mean", "util. max", "task",
                   "worst response (us)", "mean response (us)", "misses"],
                  rows, [False, False, True, True, False, True, True, True])


def _bus_table(run: RunData) -> str:
    b = run.summary.get("bus", {})
    row = [_num(b.get("load_mean"), 0.01) + " %", _num(b.get("load_max"), 0.01) + " %",
           _num(b.get("worst_frame_latency_ns"), 1e3), _e(b.get("frames"))]
    extra = [(k, v) for k, v in b.items()
             if k not in ("load_mean", "load_max", "worst_frame_latency_ns", "frames")
             and isinstance(v, (str, int, float))]
    return _table(["load mean", "load max", "worst frame latency (us)", "frames"]
                  + [k for k, _ in extra], [row + [_e(v) for _, v in extra]],
                  [True, True, True, True] + [False] * len(extra))


def _response_table(run: RunData) -> str:
    from rtemu.report._stream import percentiles

    rows = []
    for (n, t), counts in sorted(run.responses.items()):
        jobs = sum(counts.values())
        if jobs == 0:
            continue
        p = percentiles(counts, [0, 50, 99, 100])
        rows.append([_e(n), _e(t), str(jobs)] + [f"{v / 1e3:.1f}" for v in p])
    return _table(["node", "task", "jobs", "min (us)", "median (us)", "p99 (us)", "max (us)"],
                  rows, [False, False, True, True, True, True, True])


def _misses_table(run: RunData, limit: int = 12) -> str:
    if not run.miss_count:
        return "<p>No deadline misses.</p>"
    worst = run.misses[:limit]
    by_cause = ", ".join(f"{_e(c)} {n}" for c, n in sorted(run.miss_causes.items()))
    rows = [[_e(m.get("cycle")), _e(m.get("node")), _e(m.get("task")), _e(m.get("joint")),
             _num(m.get("lateness_ns"), 1e3), _e(m.get("cause"))] for m in worst]
    return (f"<p>{run.miss_count} miss(es) (by cause: {by_cause}); "
            f"the {len(worst)} latest:</p>"
            + _table(["cycle", "node", "task", "joint", "lateness (us)", "cause"], rows,
                     [True, False, False, True, True, False]))


def _joints_table(run: RunData) -> str:
    rows = [[_e(j), _e(v.get("structure")), _e(v.get("law", "")),
             _num(v.get("rms_tracking_error_rad"), fmt="{:.3g}"),
             _num(v.get("max_tracking_error_rad"), fmt="{:.3g}"),
             _num(v.get("final_loss"), fmt="{:.3g}")]
            for j, v in run.summary.get("joints", {}).items()]
    return _table(["joint", "structure", "law", "RMS tracking error (rad)",
                   "max tracking error (rad)", "final loss (rad²)"],
                  rows, [True, False, False, True, True, True])


def write_report(run_dir: Path, out: Path | None = None) -> Path:
    """Write the HTML report of ``run_dir`` and its PNG images; return the HTML path.

    Parameters
    ----------
    run_dir : Path
        A run directory written by ``rtemu run`` (summary.json, misses.jsonl, jobs.csv,
        frames.log, trace.json).
    out : Path, optional
        Where to write the HTML; ``run_dir / "report.html"`` by default. The PNGs go beside
        it as ``report_*.png`` and are also embedded, so the HTML file stands alone.

    Raises
    ------
    rtemu.errors.DataFileError
        The run directory is incomplete (the message lists the missing files) or a file in it
        is malformed.
    """
    from rtemu.report import html_plots as plots

    run = load_run(Path(run_dir))
    out = Path(out) if out is not None else run.path / "report.html"
    out.parent.mkdir(parents=True, exist_ok=True)
    png = lambda name: out.parent / f"{out.stem}_{name}.png"  # noqa: E731
    wc = worst_cycle(run)
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'>"
             f"<title>rtemu report: {_e(run.summary.get('scenario'))}</title>"
             f"<style>{_CSS}</style></head><body>",
             f"<h1>rtemu run report: {_e(run.summary.get('scenario'))}</h1>",
             f"<p class='muted'>run directory {_e(run.path)}</p>",
             _verdict(run),
             "<h2>Nodes</h2>", _nodes_table(run),
             "<h2>Bus</h2>", _bus_table(run),
             "<h2>Worst cycle</h2>"]
    if wc is None:
        parts.append("<p>No jobs were logged.</p>")
    else:
        parts += [f"<p>{_e(wc.reason)}.</p>",
                  _img(plots.plot_gantt(run, wc, png("gantt")), "worst-cycle timeline")]
    parts += ["<h2>Deadline misses</h2>", _misses_table(run),
              "<h2>Response times per task</h2>",
              _img(plots.plot_response(run, png("response")), "response-time distribution"),
              _response_table(run),
              "<h2>Bus load over time</h2>",
              _img(plots.plot_bus_load(run, png("bus_load")), "bus load over time"),
              "<h2>Tracking error and identification loss per joint</h2>", _joints_table(run),
              _img(plots.plot_joints(run, png("joints")), "tracking error and loss per joint")]
    from rtemu.report.plant_trace import PLANT_TRACE, plot_plant_trace

    if (run.path / PLANT_TRACE).is_file():  # a live plant run's own trace
        parts += ["<h2>The plant's trace</h2>",
                  _img(plot_plant_trace(run.path / PLANT_TRACE, png("plant")), "plant trace")]
    parts.append("</body></html>")
    out.write_text("\n".join(parts))
    return out
