"""quality.collected: ResultWarnings gathered once each, other warnings passed on."""

from __future__ import annotations

import warnings

import pytest

from tail_buffet_ros.quality import collected, warn


@pytest.fixture
def bounded_warnings(monkeypatch):
    """At most 50 warning records: a warning shown while recording is recorded again, without
    end (the bug this guards against), and fails instead of filling the memory."""

    class Bounded(warnings.WarningMessage):
        made = 0

        def __init__(self, *args, **kwargs):
            Bounded.made += 1
            if Bounded.made > 50:
                raise RuntimeError("a warning re-recorded without end")
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(warnings, "WarningMessage", Bounded)


def test_collected_gathers_result_warnings_and_passes_the_others_on_once(bounded_warnings):
    shown = []

    def show(message, category, filename, lineno, file=None, line=None):
        shown.append((category, str(message)))

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = show
        with collected() as messages:
            warn("fit above tolerance")
            warn("fit above tolerance")
            warnings.warn("overflow encountered in square", RuntimeWarning)
            warn("mode outside the table")
    assert messages == ["fit above tolerance", "mode outside the table"]
    assert shown == [(RuntimeWarning, "overflow encountered in square")]


def test_collected_passes_on_the_body_error(bounded_warnings):
    with pytest.raises(KeyError), warnings.catch_warnings(), collected():
        warnings.simplefilter("always")
        warnings.warn("shown on the way out", RuntimeWarning)
        raise KeyError("body")
