"""Warnings about results that may be unreliable: one kind, raised by the numerical core.

A stage that computes something it cannot vouch for (a rational fit above its tolerance, two
flutter methods that disagree, a mode outside the tabulated reduced frequencies) calls
:func:`warn`. The ``tail-buffet`` commands collect these with :func:`collected` and print each on
stderr as ``WARNING:``, list them under ``warnings`` in the JSON summary, and with ``--strict``
exit non-zero. They are ordinary Python warnings (:class:`ResultWarning`), so a script using the
library sees them too and can turn them into errors with ``warnings.simplefilter("error",
ResultWarning)``.
"""

from __future__ import annotations

import contextlib
import warnings
from typing import Iterator


class ResultWarning(UserWarning):
    """A computed result may be wrong or outside its validated range."""


def warn(message: str) -> None:
    """Raise a :class:`ResultWarning` with ``message`` (one sentence naming the numbers)."""
    warnings.warn(message, ResultWarning, stacklevel=2)


@contextlib.contextmanager
def collected() -> Iterator[list[str]]:
    """Collect the messages of every :class:`ResultWarning` raised inside, each once, in order.

    Other warnings are passed on to the usual display after the block.
    """
    messages: list[str] = []
    others: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ResultWarning)
            try:
                yield messages
            finally:
                for w in caught:
                    if not issubclass(w.category, ResultWarning):
                        others.append(w)
                    elif str(w.message) not in messages:
                        messages.append(str(w.message))
    finally:
        # Shown after the recording ends: inside it, showing one appends it to ``caught`` again.
        for w in others:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
