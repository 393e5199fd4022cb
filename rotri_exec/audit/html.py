"""``report.html``: a self-contained page (inline CSS and a few lines of JS, images beside it)."""

from __future__ import annotations

import html
import json

SEVERITY_COLOURS = {"pass": "#e8f5e9", "near_miss": "#fffde7", "warning": "#fff3e0", "error": "#ffebee",
                    "critical": "#f8bbd0"}

_JS = """
function sortTable(col, numeric) {
  const tb = document.getElementById('episodes').tBodies[0];
  const rows = Array.from(tb.rows);
  const th = document.getElementById('episodes').tHead.rows[0].cells[col];
  const asc = th.dataset.dir !== 'asc';
  th.dataset.dir = asc ? 'asc' : 'desc';
  rows.sort((a, b) => {
    let x = a.cells[col].dataset.v, y = b.cells[col].dataset.v;
    if (numeric) { x = parseFloat(x); y = parseFloat(y);
      if (isNaN(x)) x = -Infinity; if (isNaN(y)) y = -Infinity; }
    return (x < y ? -1 : x > y ? 1 : 0) * (asc ? 1 : -1);
  });
  rows.forEach(r => tb.appendChild(r));
}
document.addEventListener('DOMContentLoaded', () => {
  document.body.dataset.ready = document.getElementById('episodes').tBodies[0].rows.length;
});
"""

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px}
td,th{border:1px solid #ccc;padding:3px 6px;text-align:left}
th{background:#eee;cursor:pointer}
.num{text-align:right;font-variant-numeric:tabular-nums}
img{max-width:100%;border:1px solid #ddd;margin:4px}
.grid{display:flex;flex-wrap:wrap;gap:8px}
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(x, fmt: str, scale: float = 1.0) -> tuple[str, str]:
    if x is None:
        return "", "-"
    return repr(float(x)), format(float(x) * scale, fmt)


def render_html(summary, rows: list[dict], images: dict, series: list[dict], manifest: dict, stats=None) -> str:
    s = summary.to_dict()
    head = [("episodes", s["total"]), ("unreadable", s["unreadable"])]
    head += [(f"status {k}", v) for k, v in sorted(s["by_status"].items())]
    head += [(f"severity {k}", v) for k, v in s["by_severity"].items() if v]
    head += [(f"failing {k}", v) for k, v in sorted(s["failed_checks"].items())]
    head += [(f"near miss {k}", v) for k, v in sorted(s["near_misses"].items())]
    mi, md = s["min_inter_arm_distance"], s["max_closure_drift_mm"]
    if mi["value"] is not None:
        head.append(("min inter-arm distance", f"{100 * mi['value']:.2f} cm ({mi['id']})"))
    if md["value"] is not None:
        head.append(("max closure drift", f"{md['value']:.2f} mm ({md['id']})"))
    if stats is not None:
        head.append(("run", (f"{stats.backend}, {stats.workers} worker(s), {stats.audited} audited in "
                             f"{stats.wall_s:.1f} s, {stats.resumed} resumed")))
    out = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>rotri-exec audit</title>",
           f"<style>{_CSS}</style><script>{_JS}</script></head><body>",
           "<h1>rotri-exec audit</h1>", "<h2>Summary</h2><table id='summary'>"]
    out += [f"<tr><th>{_e(k)}</th><td class='num'>{_e(v)}</td></tr>" for k, v in head]
    out.append("</table>")
    out.append("<h2>Dataset</h2><div class='grid'>")
    for key in ("distance", "drift"):
        if key in images:
            out.append(f"<img src='{_e(images[key])}' alt='{_e(key)} histogram'>")
    out.append("</div>")
    if series:
        out.append("<h2>Worst episodes over time</h2><div class='grid'>")
        for it in series:
            link = (f" &middot; <a href='{_e(it['meshcat'])}'>meshcat</a>" if it.get("meshcat") else "")
            out.append(f"<figure><img src='{_e(it['file'])}' alt='{_e(it['id'])}'>"
                       f"<figcaption>{_e(it['id'])}{link}</figcaption></figure>")
        out.append("</div>")
    cols = [("episode", False), ("status", False), ("severity", True), ("score", True), ("steps", True),
            ("failed checks (step)", False), ("min inter-arm [cm]", True), ("max drift [mm]", True),
            ("max |qd| [rad/s]", True), ("max |qdd| [rad/s^2]", True), ("plan", False)]
    out.append(f"<h2>Episodes</h2><p>{len(rows)} of {s['total']} shown, worst first; click a header to "
               "sort (report.json lists every finding).</p><table id='episodes'><thead><tr>")
    out += [f"<th onclick='sortTable({i}, {str(num).lower()})'>{_e(c)}</th>" for i, (c, num) in enumerate(cols)]
    out.append("</tr></thead><tbody>")
    for r in rows:
        failed = "; ".join(f"{f['check']} ({f['step']})" if f["step"] is not None else f["check"]
                           for f in r["failed"])
        tip = " | ".join(f["message"] for f in r["failed"])
        name = _e(r["id"]) + (f" <a href='{_e(r['meshcat'])}'>[3D]</a>" if r.get("meshcat") else "")
        cells = [(r["id"], name), (r["status"], _e(r["status"])),
                 (r["rank"], _e(r["severity"])), _num(r["score"], ".3g"), (r["T"], _e(r["T"])),
                 (failed, _e(failed)), _num(r["min_inter_arm_distance"], ".2f", 100.0),
                 _num(r["max_closure_drift_mm"], ".2f"), _num(r["max_joint_velocity"], ".2f"),
                 _num(r["max_joint_acceleration"], ".2f"), (r["plan"] or "", _e(r["plan"] or "-"))]
        colour = SEVERITY_COLOURS.get(r["severity"], "#fff")
        out.append(f"<tr style='background:{colour}' title='{_e(tip)}'>" +
                   "".join(f"<td data-v='{_e(v)}'>{t}</td>" for v, t in cells) + "</tr>")
    out.append("</tbody></table>")
    out.append(f"<h2>Configuration</h2><pre>{_e(json.dumps(manifest.get('config'), indent=1))}</pre>")
    out.append("</body></html>")
    return "\n".join(out)
