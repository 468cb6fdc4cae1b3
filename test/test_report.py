"""``tail-buffet report`` (``analysis.report``, ``report_html``): the page a design reviewer reads.

A small real run (coarse tail: model, aero, buffet, design and simulate with ``--out``, as
``./run.sh`` runs them) is rendered, then opened in headless Chromium (Debian's ``chromium``;
``.ci/run`` installs it) with every network route closed: no script error, every image and
interactive plot drawn with a size, and every figure the page shows equal to the run's
``summary.json`` to the digits shown. The screenshot stays in the test's temporary folder.
The verdict logic is checked on hand-made summaries (a target missed, a warning, a stage not
run), so that a page that always says "met" fails.
"""

from __future__ import annotations

import html
import json
import math
import os
import re
import shutil
import subprocess
import time
from html.parser import HTMLParser
from pathlib import Path

import pytest
from conftest import coarse_control_yaml

from tail_buffet_ros.analysis.report import headline, read_stages
from tail_buffet_ros.analysis.report_html import render, write_report
from tail_buffet_ros.cli.main import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


class Rows(HTMLParser):
    """The figure rows of the page: (key, raw JSON, shown value, verdict cell)."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "tr" and "data-key" in a:
            self.rows.append({"key": a["data-key"], "raw": a["data-raw"], "cells": []})
        elif tag == "td" and self.rows and self._cell is None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self.rows[-1]["cells"].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _rows(page: str) -> list[dict]:
    p = Rows()
    p.feed(page)
    return p.rows


@pytest.fixture(scope="module")
def small_run(tmp_path_factory, default_raw):
    """A coarse tail's stages run with --out, as run.sh runs them."""
    root = tmp_path_factory.mktemp("report")
    config = coarse_control_yaml(root / "coarse.yaml", default_raw)
    out = root / "out"
    stages = {
        "model": [],
        "aero": [],
        "buffet": [],
        "design": ["--controller", "sof"],
        "simulate": ["--controller", "sof", "--duration", "4", "--seed", "3"],
    }
    for stage, extra in stages.items():
        argv = [stage, "--config", str(config), "--out", str(out / stage), "-q", *extra]
        assert main(argv) == 0, stage
    return out


def test_every_stage_leaves_its_summary_with_the_provenance(small_run):
    for stage in ("model", "aero", "buffet", "design", "simulate"):
        s = json.loads((small_run / stage / "summary.json").read_text())
        p = s["provenance"]
        assert p["command"] == stage and p["argv"][1] == stage
        assert re.fullmatch(r"[0-9a-f]{64}", p["config_sha256"])
        assert p["libraries"]["numpy"] and p["started"] <= p["finished"]
        assert isinstance(s["warnings"], list)


def test_the_figures_shown_are_the_runs_json(small_run):
    page = render(small_run)
    rows = [r for r in _rows(page) if r["key"] and r["raw"]]
    assert len(rows) >= 25
    summaries = {r.stage.folder: r.summary for r in read_stages(small_run) if r.summary}
    checked = 0
    for row in rows:
        stage = next(st for st, s in summaries.items() if _holds(s, row))
        value = _value(summaries[stage], row["key"])
        assert json.loads(row["raw"]) == value, row
        shown = re.match(r"[-+]?(\d[\d.]*)(e[-+]?\d+)?", row["cells"][1])
        if isinstance(value, float) and value and shown:  # the digits shown are the JSON's
            number = float(shown.group(0))
            mantissa = shown.group(1).replace(".", "").lstrip("0") or "0"
            digits = len(mantissa)
            half_ulp = 0.5 * 10 ** (math.floor(math.log10(abs(number))) - digits + 1)
            # in the row's unit: 1, 100 (%) or 1e3 (mm, ms), rounded to the digits shown
            units = [u for u in (1.0, 100.0, 1e3) if abs(number - u * value) <= 1.0001 * half_ulp]
            assert units, (row, value)
            checked += 1
    assert checked >= 15


def _value(summary: dict, key: str):
    value = summary
    for part in key.split("."):
        value = value[int(part)] if isinstance(value, list) else value[part]
    return value


def _holds(summary: dict, row: dict) -> bool:
    try:
        return json.loads(row["raw"]) == _value(summary, row["key"])
    except (KeyError, IndexError, TypeError, ValueError):
        return False


def _write(folder: Path, summary: dict) -> None:
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(summary))


def test_a_missed_target_a_warning_and_a_stage_not_run_are_shown(tmp_path):
    _write(
        tmp_path / "design",
        {
            "controller": "sof",
            "reduction_pct": 40.0,
            "max_3sigma_voltage": 640.0,
            "voltage_limit": 600.0,
            "meets_voltage_limit": False,
            "gain_margin_db": 7.0,
            "requirements": {"met": True, "targets": {"gain_margin_db": 6.0}},
            "warnings": ["control: the design is over the voltage limit"],
        },
    )
    page = render(tmp_path)
    unmet = page[page.index('id="unmet"') :].split("</div>")[0]
    assert "1 target(s) not met" in unmet and "largest 3-sigma voltage" in unmet
    assert "1 warning(s)" in page and "over the voltage limit" in page
    assert "Not run (no sil/summary.json)" in page
    by_label = {r["cells"][0]: r["cells"] for r in _rows(page)}
    assert by_label["largest 3-sigma voltage"][3] == "NOT MET"
    assert by_label["common-mode gain margin"][3] == "met"
    lines = headline(tmp_path)
    design = next(line for line in lines if line.split()[0] == "design")
    assert "3-sigma 640 V NOT MET" in design  # a missed target is in the short summary
    count = next(line for line in lines if line.split()[0] == "warnings")
    assert count.split()[1] == "1" and "over the voltage limit" in lines[-1]


def test_an_empty_folder_or_a_broken_summary_is_a_clear_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no stage summary found" in capsys.readouterr().err
    (tmp_path / "design").mkdir()
    (tmp_path / "design" / "summary.json").write_text('{"controller": "rdl')  # cut short
    assert main(["report", str(tmp_path)]) == 2
    assert "design/summary.json: not readable" in capsys.readouterr().err


def _chromium(args: list[str], timeout: float = 120) -> subprocess.CompletedProcess:
    offline = [
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-extensions",
        "--proxy-server=127.0.0.1:9",  # every network route closed: the page needs none
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=15000",
    ]
    env = {**os.environ, "HOME": str(Path(args[-1]).parent)}
    return subprocess.run(
        [CHROMIUM, *offline, *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.slow
def test_the_report_renders_offline_in_chromium(small_run):
    if CHROMIUM is None:
        if os.environ.get("TAIL_BUFFET_BROWSER_TEST") == "required" or os.environ.get("CI"):
            pytest.fail("chromium is not installed (.ci/run installs Debian's chromium)")
        pytest.skip("chromium is not installed (apt install chromium)")
    start = time.monotonic()
    path = write_report(small_run)
    assert time.monotonic() - start < 60  # the 3 s target is a benchmark's (bench/), not this
    page = path.read_text()
    markup = re.sub(r"<script>.*?</script>", "", page, flags=re.S)  # plotly.js names URLs
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", markup)  # nothing to fetch
    dom = _chromium(["--dump-dom", path.as_uri()])
    assert dom.returncode == 0, dom.stderr[-2000:]
    found = re.findall(r'<pre id="self-check"[^>]*>(.*?)</pre>', dom.stdout, re.S)
    assert found, dom.stdout[-2000:]
    check = json.loads(html.unescape(found[-1]))
    assert check["errors"] == []
    assert check["overflow"] <= 0, check["widest"]  # the page fits its window's width
    assert "Uncaught" not in dom.stderr and "ERR_" not in _console(dom.stderr)
    pngs = sorted(p.name for p in small_run.glob("*/*.png"))
    assert sorted(name for name, *_ in check["images"]) == pngs and len(pngs) >= 8
    assert all(w > 100 and h > 100 for _, w, h in check["images"]), check["images"]
    assert len(check["plots"]) >= 1 and all(w > 200 and h > 200 for _, w, h in check["plots"])
    shot = small_run / "report.png"
    taken = _chromium([f"--screenshot={shot}", "--window-size=1280,2400", path.as_uri()])
    assert taken.returncode == 0 and shot.stat().st_size > 50_000, taken.stderr[-2000:]


def _console(stderr: str) -> str:
    """The page's console lines of Chromium's log."""
    return "\n".join(line for line in stderr.splitlines() if "CONSOLE" in line)
