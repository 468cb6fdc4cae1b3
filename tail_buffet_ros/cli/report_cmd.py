"""``tail-buffet report OUT [--open]``: the run in OUT as one self-contained HTML page.

Reads what the stages left in OUT (``OUT/<stage>/summary.json`` and plots, written by each
command run with ``--out OUT/<stage>``, as ``./run.sh`` does) and writes ``OUT/report.html``:
per stage its key figures beside their reference or target, every plot, every warning at the
top, the provenance. It opens offline. See :mod:`tail_buffet_ros.analysis.report`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``report``."""
    parser.add_argument("folder", type=Path, metavar="OUT", help="the run's output folder")
    parser.add_argument(
        "--open", action="store_true", help="open the report in the default browser"
    )


def run_report(args: argparse.Namespace) -> dict[str, Any]:
    """Write ``OUT/report.html``; print the headline figures (unless ``--json``)."""
    import webbrowser

    from ..analysis.report import headline, read_stages
    from ..analysis.report_html import write_report

    if not args.folder.is_dir():
        raise ValueError(f"report: {args.folder} is not a folder (the run's --out parent)")
    results = read_stages(args.folder)  # read once: the page and the summary show the same
    try:
        path = write_report(args.folder, results)
    except FileNotFoundError as err:
        raise ValueError(f"report: {err}") from None
    lines = headline(args.folder, results)
    if not args.json:
        print("\n".join(lines), file=sys.stdout)
    if args.open:
        webbrowser.open(path.resolve().as_uri())
    return {"report": str(path), "headline": lines}
