"""Argument types shared by several commands."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import interface


def add_export(parser: argparse.ArgumentParser, contents: str, formats: str = "FILE.npz") -> None:
    """``--export FILE``: a command's arrays (``contents``) written as ``formats``."""
    parser.add_argument(
        "--export", type=Path, default=None, metavar=formats, help=f"write {contents}"
    )


def namespace_argument(text: str) -> str:
    """``--namespace``: an absolute ROS namespace (:func:`interface.checked_namespace`)."""
    try:
        return interface.checked_namespace(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def tails_argument(text: str) -> tuple[str, ...]:
    """``--tails left,right``: two or more distinct fin names, each a ROS name (its namespace
    is /<name>)."""
    names = tuple(n.strip() for n in text.split(","))
    try:
        for name in names:
            interface.checked_namespace(f"/{name}")
            if "/" in name:
                raise ValueError(name)
    except ValueError:
        names = ()
    if len(names) < 2 or len(set(names)) < len(names):
        raise argparse.ArgumentTypeError(
            f"{text!r}; allowed: two or more distinct fin names of letters, digits and '_', "
            "separated by commas, e.g. left,right"
        )
    return names
