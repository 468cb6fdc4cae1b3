"""Options and argument types shared by several commands (one definition each)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import interface


def add_export(parser: argparse.ArgumentParser, contents: str, formats: str = "FILE.npz") -> None:
    """``--export FILE``: a command's arrays (``contents``) written as ``formats``."""
    parser.add_argument(
        "--export", type=Path, default=None, metavar=formats, help=f"write {contents}"
    )


def add_controller(
    parser: argparse.ArgumentParser, choices: tuple[str, ...], what: str = "controller"
) -> None:
    """``--controller NAME``, one of ``choices`` (default: the config's)."""
    parser.add_argument(
        "--controller",
        choices=choices,
        default=None,
        help=f"{what} (default: control.controller of the config)",
    )


def add_namespace(parser: argparse.ArgumentParser, whose: str) -> None:
    """``--namespace /NS``: the suite's ROS namespace (``whose``: of what, in the help)."""
    parser.add_argument(
        "--namespace",
        type=namespace_argument,
        default=interface.NAMESPACE,
        help=f"ROS namespace {whose} (default: {interface.NAMESPACE})",
    )


def add_tails(parser: argparse.ArgumentParser, help: str) -> None:
    """``--tails A,B``: a twin-tail run, each fin in /<name> (:func:`tails_argument`)."""
    parser.add_argument("--tails", type=tails_argument, default=(), metavar="A,B", help=help)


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
