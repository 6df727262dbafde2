"""Figures and the self-contained HTML report of an ITT run (ch. 7.5).

Figures: the fleet's tracks over the port (lanes, berths), velocities and forces against
their limits (Figures 7.7–7.8), cargo on board (7.6), request execution — window,
scheduled and actual service spans, closed loop and open loop (7.10–7.11) — actual berth
occupation (7.14), separation over time against D_s, waiting per berth, and an interactive
replay of the fleet (canvas and slider, data inline). The figures that grow with the fleet
and the requests (tracks, requests, berths) switch to summaries where one mark per vessel or
request would no longer be legible (:mod:`waterborne.report.scale`; drawn by
:mod:`~waterborne.report.traffic`, :mod:`~waterborne.report.requests` and
:mod:`~waterborne.report.berths`). ``write_report`` puts them, a metrics table and the
schedules into one ``report.html`` that opens offline.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from waterborne.io import atomic_write_text  # noqa: E402
from waterborne.report import berths, fleet_gantt, loop_title, requests, save_figure, traffic  # noqa: E402
from waterborne.sim.metrics import fleet_arrays  # noqa: E402


def _colour(k: int):
    return plt.get_cmap("tab10")(k % 10)


def plot_fleet_map(out, path) -> Path:
    """Tracks of every vessel on the lanes, berths marked (:func:`waterborne.report.traffic.plot_fleet_map`)."""
    return traffic.plot_fleet_map(out, path)


def plot_separation(outcomes: dict, path) -> Path:
    """Least separation per step among hulls not both moored, per loop, against D_s
    (:func:`waterborne.report.traffic.plot_separation`)."""
    return traffic.plot_separation(outcomes, path)


def plot_berth_waiting(outcomes: dict, path) -> Path:
    """Per berth and loop, the wait before service, for the berth and for the release
    (:func:`waterborne.report.berths.plot_berth_waiting`)."""
    return berths.plot_berth_waiting(outcomes, path)


def plot_fleet_states(out, path) -> Path:
    """Surge, sway, yaw rate and the three forces of every vessel against the limits (Figures 7.7–7.8)."""
    scn = out.sim.scenario
    lim = scn.vessel_type.limits
    keys = [("u_mps", "u [m/s]", 0), ("v_mps", "v [m/s]", 1), ("r_radps", "r [rad/s]", 2),
            ("tau_u_N", "τ_u [N]", 0), ("tau_v_N", "τ_v [N]", 1), ("tau_r_Nm", "τ_r [N·m]", 2)]
    fig, axes = plt.subplots(6, 1, figsize=(9, 12), sharex=True)
    for ax, (key, label, i) in zip(axes, keys):
        lo, hi = (lim.nu_min[i], lim.nu_max[i]) if key.endswith(("mps", "radps")) else (lim.tau_min[i], lim.tau_max[i])
        for k, vid in enumerate(out.missions):
            rows = out.sim.vessel(vid)
            ax.plot(rows["t_s"], rows[key], color=_colour(k), lw=0.9, label=vid)
        for b in (lo, hi):
            if np.isfinite(b):
                ax.axhline(b, color="r", lw=0.8, ls="--")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"velocities and forces against their limits ({out.mode} loop)")
    return save_figure(fig, path)


def plot_cargo(out, path) -> Path:
    """Containers on board over time, actual, with the capacity Q (Figure 7.6); beyond 6 vessels one
    colour-coded row per vessel (:func:`waterborne.report.fleet_gantt.plot_load_rows`)."""
    if len(out.missions) > fleet_gantt.FEW_VESSELS:
        ids, t, a = fleet_arrays(out.sim, ("load_teu",))
        profiles = {vid: (t, np.nan_to_num(a["load_teu"][i])) for i, vid in enumerate(ids) if vid in out.missions}
        return fleet_gantt.plot_load_rows(list(out.missions), profiles, float(out.instance.capacity_teu),
                                          float(t[-1]) + float(out.sim.sampling_time_s) if len(t) else 1.0, path,
                                          f"cargo on board ({out.mode} loop), one row per vessel")
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for k, vid in enumerate(out.missions):
        rows = out.sim.vessel(vid)
        ax.step(rows["t_s"], rows["load_teu"], where="post", color=_colour(k), label=vid)
    ax.axhline(out.instance.capacity_teu, color="r", ls="--", lw=0.8, label="capacity Q")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("TEU on board")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"cargo on board ({out.mode} loop)")
    return save_figure(fig, path)


def plot_actual_berths(out, path, title: str | None = None) -> Path:
    """Actual berth occupation: one bar per stay (service solid, the wait before it hatched), one
    colour per vessel, or a per-berth summary for large runs (Figure 7.14;
    :func:`waterborne.report.berths.plot_occupation`)."""
    inst = out.instance
    return berths.plot_occupation(list(inst.berths), list(out.missions), berths.outcome_stays(out), path,
                                  title or f"actual berth occupation ({out.mode} loop)", n_requests=inst.n_requests)


def plot_request_execution(outcomes: dict, path) -> Path:
    """Per request: time window, initially scheduled span, actual span (on time or late), one panel
    per loop mode (Figures 7.10 and 7.11); summaries beyond 60 requests
    (:func:`waterborne.report.requests.plot_request_execution`)."""
    return requests.plot_request_execution(outcomes, path)


_REPLAY_JS = """
(function(){
const D = REPLAY_DATA, cv = document.getElementById('replay'), ctx = cv.getContext('2d');
const sl = document.getElementById('replay_t'), lab = document.getElementById('replay_label'), btn = document.getElementById('replay_play');
let bx = [Infinity, -Infinity], by = [Infinity, -Infinity];  // loops, not Math.min(...): a long run has 10^5 points
const grow = (x, y) => {bx = [Math.min(bx[0], x), Math.max(bx[1], x)]; by = [Math.min(by[0], y), Math.max(by[1], y)];};
D.lanes.forEach(l => l.forEach(p => grow(p[0], p[1])));
Object.values(D.tracks).forEach(t => t.x.forEach((x, j) => grow(x, t.y[j])));
const x0 = bx[0] - 60, x1 = bx[1] + 60, y0 = by[0] - 60, y1 = by[1] + 60;
const sc = Math.min(cv.width / (x1 - x0), cv.height / (y1 - y0));
const X = x => (x - x0) * sc, Y = y => cv.height - (y - y0) * sc;
const cols = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22', '#17becf'];
function hull(x, y, psi, L) {
  const p = [[L/2, 0], [0.3*L, L/10], [-L/2, L/10], [-L/2, -L/10], [0.3*L, -L/10]];
  const c = Math.cos(psi), s = Math.sin(psi);
  return p.map(q => [X(x + c*q[0] - s*q[1]), Y(y + s*q[0] + c*q[1])]);
}
function draw(k) {
  ctx.clearRect(0, 0, cv.width, cv.height);
  ctx.lineWidth = 6; ctx.strokeStyle = '#ddd'; ctx.lineCap = 'round';
  D.lanes.forEach(l => {ctx.beginPath(); l.forEach((p, i) => i ? ctx.lineTo(X(p[0]), Y(p[1])) : ctx.moveTo(X(p[0]), Y(p[1]))); ctx.stroke();});
  ctx.fillStyle = '#000'; ctx.font = '12px sans-serif';
  Object.entries(D.berths).forEach(([b, p]) => {ctx.fillRect(X(p[0]) - 4, Y(p[1]) - 4, 8, 8); ctx.fillText(' ' + b, X(p[0]) + 5, Y(p[1]) - 5);});
  Object.entries(D.tracks).forEach(([v, t], i) => {
    const n = Math.min(k, t.x.length - 1);
    ctx.strokeStyle = cols[i % 10]; ctx.lineWidth = 1.5; ctx.beginPath();
    for (let j = 0; j <= n; j++) { j ? ctx.lineTo(X(t.x[j]), Y(t.y[j])) : ctx.moveTo(X(t.x[j]), Y(t.y[j])); }
    ctx.stroke();
    const h = hull(t.x[n], t.y[n], t.psi[n], D.length); ctx.fillStyle = cols[i % 10]; ctx.beginPath();
    h.forEach((p, j) => j ? ctx.lineTo(p[0], p[1]) : ctx.moveTo(p[0], p[1])); ctx.closePath(); ctx.fill(); ctx.stroke();
    ctx.fillStyle = '#000'; ctx.fillText(v + ' ' + t.load[n] + ' TEU', h[0][0] + 6, h[0][1]);
  });
  lab.textContent = 't = ' + D.t[Math.min(k, D.t.length - 1)].toFixed(0) + ' s' + (D.stride > 1 ? ' (every ' + D.stride + ' steps)' : '');
}
sl.max = D.t.length - 1; sl.oninput = () => draw(+sl.value);
let timer = null;
btn.onclick = () => { if (timer) { clearInterval(timer); timer = null; btn.textContent = 'play'; return; }
  btn.textContent = 'pause'; timer = setInterval(() => { sl.value = (+sl.value + 1) % D.t.length; draw(+sl.value); }, 60); };
draw(0);
})();
"""


#: the replay shows at most this many frames: a run of more steps is decimated to every
#: ceil(steps / REPLAY_MAX_FRAMES)-th step, the last step always kept (docs/outputs.md). A 24 h day at
#: Ts = 4.18 s (20,700 steps) is shown every 6th step (25 s); ch7_itt and ch7_busy_port are shown whole
REPLAY_MAX_FRAMES = 4000


def replay_frames(n_steps: int, max_frames: int = REPLAY_MAX_FRAMES) -> tuple[np.ndarray, int]:
    """(step indices shown, stride): every ``stride``-th of ``n_steps`` steps, the last one included."""
    if n_steps <= 0:
        return np.zeros(0, dtype=int), 1
    stride = max(1, -(-n_steps // max_frames))
    idx = np.arange(0, n_steps, stride)
    if idx[-1] != n_steps - 1:
        idx = np.append(idx, n_steps - 1)
    return idx, stride


def replay_html(out, max_frames: int = REPLAY_MAX_FRAMES) -> str:
    """An interactive replay of the fleet over the port (canvas + slider, data inline, no network),
    decimated to at most ``max_frames`` frames (+ the last step; :func:`replay_frames`)."""
    scn = out.sim.scenario
    tracks = {}
    t = np.zeros(0)
    stride = 1
    for vid in out.missions:
        rows = out.sim.vessel(vid)
        idx, stride = replay_frames(len(rows["t_s"]), max_frames)
        t = rows["t_s"][idx]
        tracks[vid] = {k: np.round(rows[c][idx], 2).tolist() for k, c in (("x", "x_m"), ("y", "y_m"), ("psi", "psi_rad"))}
        load = rows["load_teu"][idx] if "load_teu" in rows else np.zeros(len(idx))
        tracks[vid]["load"] = np.round(load).astype(int).tolist()
    data = {
        "stride": int(stride),
        "t": np.round(t, 1).tolist(),
        "tracks": tracks,
        "lanes": [[[round(float(a), 1), round(float(b), 1)] for a, b in r.waypoints] for r in scn.lanes.values()],
        "berths": {b: [round(float(v), 1) for v in berth.position] for b, berth in scn.berths.items()},
        "length": float(scn.vessel_type.length_m),
    }
    return ("<div><button id='replay_play'>play</button> <input id='replay_t' type='range' min='0' value='0' style='width:70%'> "
            "<span id='replay_label'></span></div><canvas id='replay' width='800' height='900' style='border:1px solid #ddd'></canvas>"
            f"<script>const REPLAY_DATA = {json.dumps(data)};{_REPLAY_JS}</script>")


def _img(path: Path) -> str:
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.name)}" src="data:{mime};base64,{data}">'


def _table(rows: list[dict], keys: list[str]) -> str:
    def fmt(v):
        if v is None:
            return "–"
        if isinstance(v, float):
            return f"{v:.1f}" if abs(v) >= 1 or v == 0 else f"{v:.3g}"
        return html.escape(str(v))

    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join("<tr>" + "".join(f"<td>{fmt(r.get(k))}</td>" for k in keys) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def write_report(out_dir, title: str, summary: list[dict], metrics: dict, figures: list[tuple[str, Path]],
                 schedule_rows: list[dict], request_rows: dict[str, list[dict]], replay: str = "") -> Path:
    """One self-contained ``report.html`` (figures embedded as data URIs)."""
    out_dir = Path(out_dir)
    css = ("body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222}"
           "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}"
           "th{background:#eee}img{max-width:100%;border:1px solid #ddd;margin:0.5em 0}h2{border-bottom:1px solid #ccc}"
           "pre{background:#f6f6f6;padding:1em;overflow:auto;font-size:0.8em;max-height:30em}")
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title><style>{css}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>", "<h2>Summary</h2>",
             _table(summary, list(summary[0].keys()) if summary else [])]
    if replay:
        parts.append("<h2>Replay of the fleet (closed loop)</h2>" + replay)
    for name, p in figures:
        if p is not None and Path(p).exists():
            parts.append(f"<h2>{html.escape(name)}</h2>{_img(Path(p))}")
    parts.append("<h2>Requests</h2>")
    for mode, rows in request_rows.items():
        parts.append(f"<h3>{html.escape(loop_title(mode))}</h3>")
        parts.append(_table(rows, ["request", "vessel", "volume_teu", "release_s", "due_s", "scheduled_start_s",
                                   "scheduled_end_s", "actual_start_s", "actual_end_s", "delay_s"]))
    parts.append("<h2>Initial schedule</h2>")
    parts.append(_table(schedule_rows, ["vessel", "kind", "request", "berth", "arrival_s", "service_start_s",
                                        "departure_s", "load_on_arrival_teu", "speed_in_mps"]))
    parts.append("<h2>metrics.json</h2><pre>" + html.escape(json.dumps(metrics, indent=1, default=str)) + "</pre>")
    parts.append("</body></html>")
    return atomic_write_text(out_dir / "report.html", "\n".join(parts))
