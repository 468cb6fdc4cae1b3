"""The HTML of ``tail-buffet report`` (:mod:`.report`): one page with its styles, images and
plotly.js embedded, and a self-check a browser fills in (what the browser test reads)."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from .figure import PLOT_DATA
from .report import Figure, StageResult, read_stages, warnings_of

#: The file the report is written to, in OUT.
REPORT_FILE = "report.html"

#: The page's styles and its self-check script (what a browser met: script errors, each image's
#: and plot's drawn size; the browser test reads it back, ``test_report.py``), package files.
_STYLE = (Path(__file__).with_name("report.css")).read_text()
_SELF_CHECK = (Path(__file__).with_name("report_check.js")).read_text()


def _e(x: Any) -> str:
    return html.escape(str(x))


def _box(kind: str, box_id: str, inner: str) -> str:
    return f'<div class="{kind}" id="{box_id}">{inner}</div>'


def _checklist(verdicts: list[tuple[str, Figure]]) -> str:
    """Every target of the run in one table at the top: what a reviewer checks first."""
    rows = "".join(
        f"<tr><td>{_e(st)}</td><td>{_e(f.label)}</td>{_value_cell(f)}"
        f"<td>{_e(f.reference)}</td>{_verdict(f.met)}</tr>"
        for st, f in verdicts
    )
    head = "<tr><th>stage</th><th>figure</th><th>value</th><th>target</th><th></th></tr>"
    return f'<section id="targets"><h2>Targets</h2><table>{head}{rows}</table></section>'


def _value_cell(f: Figure) -> str:
    """Numbers on one line; a long text (a verdict sentence) wraps."""
    return f'<td class="{"v" if len(f.value) <= 40 else "t"}">{_e(f.value)}</td>'


def _verdict(met: bool | None) -> str:
    if met is None:
        return '<td class="na"></td>'
    return '<td class="ok">met</td>' if met else '<td class="no">NOT MET</td>'


def _table(figures: list[Figure]) -> str:
    rows = []
    for f in figures:
        raw = "" if f.raw is None or isinstance(f.raw, (dict, list)) else _e(json.dumps(f.raw))
        rows.append(
            f'<tr data-key="{_e(f.key)}" data-raw="{raw}"><td>{_e(f.label)}</td>'
            f"{_value_cell(f)}<td>{_e(f.reference)}</td>{_verdict(f.met)}</tr>"
        )
    head = "<tr><th>figure</th><th>value</th><th>reference or target</th><th></th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"


def _image(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (
        f'<figure><img alt="{_e(path.name)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{_e(path.name)}</figcaption></figure>"
    )


def _plot(div_id: str, data: dict) -> str:
    """An interactive plot (plotly, drawn by the embedded plotly.js) of a ``.plot.json``."""
    traces = []
    for s in data["series"]:
        if data.get("kind") == "bars":
            traces.append({"type": "bar", "name": s["name"], "x": s["x"], "y": s["y"]})
        else:
            line = {"width": 1.2, **({"dash": s["dash"]} if s.get("dash") else {})}
            traces.append(
                {
                    "type": "scatter",
                    "mode": "lines",
                    "name": s["name"],
                    "x": s["x"],
                    "y": s["y"],
                    "line": line,
                }
            )
    layout = {
        "xaxis": {"title": {"text": data["x_label"]}},
        "yaxis": {
            "title": {"text": data["y_label"]},
            "type": "log" if data["log_y"] else "linear",
        },
        "margin": {"l": 70, "r": 20, "t": 20, "b": 50},
        "legend": {"orientation": "h"},
    }
    return (
        f'<div class="plot" id="{_e(div_id)}"></div><script>Plotly.newPlot('
        f'"{div_id}",{json.dumps(traces)},{json.dumps(layout)},'
        '{"displaylogo":false,"responsive":true});</script>'
    )


def _provenance(results: list[StageResult]) -> str:
    rows, libs = [], None
    for r in results:
        p = (r.summary or {}).get("provenance")
        if not p:
            continue
        libs = libs or p.get("libraries")
        m = p.get("machine") or {}
        rows.append(
            f"<tr><td>{_e(r.stage.folder)}</td><td><code>{_e(' '.join(p.get('argv', [])))}"
            f"</code></td><td>{_e(p.get('started'))} - {_e(p.get('finished'))}</td>"
            f"<td>{_e(m.get('load_average'))}</td></tr>"
        )
    first = next(
        (r.summary["provenance"] for r in results if r.summary and r.summary.get("provenance")), {}
    )
    m = first.get("machine") or {}
    facts = [
        ("config", first.get("config")),
        ("config SHA-256", first.get("config_sha256")),
        (
            "package",
            f"tail_buffet_ros {first.get('package_version')}, commit {first.get('commit')}",
        ),
        ("Python", first.get("python")),
        ("machine", f"{m.get('system')}, {m.get('cpu')}, {m.get('cpus')} CPUs"),
        ("libraries", ", ".join(f"{k} {v}" for k, v in (libs or {}).items() if v)),
    ]
    table = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in facts)
    runs = "<tr><th>stage</th><th>command</th><th>UTC</th><th>load (1, 5, 15 min)</th></tr>"
    return f"<table>{table}</table><table>{runs}{''.join(rows)}</table>"


def _sil_notes(out: Path, s: dict) -> str:
    mcap, layout = s.get("mcap") or s.get("file"), out / "sil" / "foxglove_layout.json"
    how = (
        f"<p>The recording: <code>{_e(mcap)}</code>. To look at it in Foxglove: open it with "
        "<i>Open local file</i>"
        + (
            f", then <i>Layouts, Import from file</i>: <code>{_e(layout)}</code>"
            if layout.exists()
            else ""
        )
        + ". Live, during a run: <code>tail-buffet sil --foxglove</code>.</p>"
    )
    return how


def render(out: Path, results: list[StageResult] | None = None) -> str:
    """The report of the run in ``out`` as one HTML document (``results``: its stages, when
    already read)."""
    import plotly.offline

    results = read_stages(out) if results is None else results
    present = [r for r in results if r.summary is not None]
    if not present:
        raise FileNotFoundError(
            f"{out}: no stage summary found (OUT/<stage>/summary.json; run the stages with "
            f"--out {out}/<stage>, as ./run.sh does)"
        )
    warned = warnings_of(results)
    verdicts = [(r.stage.folder, f) for r in present for f in r.figures if f.met is not None]
    failed = [(st, f) for st, f in verdicts if not f.met]
    if warned:
        items = "".join(f"<li><b>{_e(st)}</b>: {_e(w)}</li>" for st, w in warned)
        box = _box("warn", "warnings", f"<b>{len(warned)} warning(s)</b><ul>{items}</ul>")
    else:
        box = _box("good", "warnings", "No warnings: every stage ran within its checks.")
    if failed:
        items = "".join(
            f"<li><b>{_e(st)}</b>: {_e(f.label)} {_e(f.value)} (target {_e(f.reference)})</li>"
            for st, f in failed
        )
        box += _box("warn", "unmet", f"<b>{len(failed)} target(s) not met</b><ul>{items}</ul>")
    else:
        box += _box("good", "unmet", f"All {len(verdicts)} targets shown are met.")
    box += _checklist(verdicts)
    nav = "".join(f'<a href="#{r.stage.folder}">{_e(r.stage.title)}</a>' for r in present)
    sections = []
    for r in results:
        st = r.stage
        eq = f' <span class="eq">{_e(st.equations)}</span>' if st.equations else ""
        if r.summary is None:
            sections.append(
                f'<section id="{st.folder}"><h2>{_e(st.title)}{eq}</h2>'
                f'<p class="na">Not run (no {st.folder}/summary.json).</p></section>'
            )
            continue
        body = [f"<p>{_e(st.note)}</p>" if st.note else "", _table(r.figures)]
        if st.folder == "sil":
            body.append(_sil_notes(out, r.summary))
        for i, (path, data) in enumerate(r.plots):
            body.append(f"<h3>{_e(path.name.removesuffix(PLOT_DATA))} (interactive)</h3>")
            body.append(_plot(f"plot-{st.folder}-{i}", data))
        body += [_image(p) for p in r.images]
        sections.append(
            f'<section id="{st.folder}"><h2>{_e(st.title)}{eq}</h2>{"".join(body)}</section>'
        )
    title = "tail_buffet_ros report"
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
        f'<meta name="viewport" content="width=device-width"><style>{_STYLE}</style>'
        f"<script>{_SELF_CHECK}</script><script>{plotly.offline.get_plotlyjs()}</script></head>"
        f"<body><header><h1>{title}</h1><nav>{nav}</nav></header><main>{box}"
        f'{"".join(sections)}<section id="provenance"><h2>Provenance</h2>'
        f"{_provenance(results)}</section></main></body></html>"
    )


def write_report(out: Path, results: list[StageResult] | None = None) -> Path:
    """``out/report.html`` (``results`` as :func:`render`)."""
    path = out / REPORT_FILE
    path.write_text(render(out, results), encoding="utf-8")
    return path
