"""Two network namespaces joined by a veth pair, for tests of a real link between two nodes.

    pair = NetnsPair.create()            # tbr<id>a, tbr<id>b; veth tbr<id>va <-> tbr<id>vb
    try:
        proc = pair.popen("a", [...], env=..., stdout=...)   # ip netns exec tbr<id>a ...
        pair.link("down"); ...; pair.link("up")
    finally:
        pair.delete()

Each namespace has only ``lo`` (up) and its end of the veth pair, with a /30 address of
10.231.<n>.0/30 (``.1`` in a, ``.2`` in b), the other end's MAC known (no ARP: see
``know_neighbours``) and no other route: nothing a process inside sends can
reach anything but the other namespace. ``netns_available()`` tells whether this machine lets
us do it (root, ``ip netns add`` works). Namespaces left by an earlier run (``tbr*`` with the
same names) are deleted before creating; ``delete_leftovers()`` removes the pairs of this
module's naming that no process is in any more.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
import subprocess
import time
from dataclasses import dataclass

PREFIX = "tbr"
NAME_RE = re.compile(rf"^{PREFIX}[0-9a-f]{{6}}[ab]$")
IP_TIMEOUT_S = 10.0
# A veth end set up is operationally UP only some milliseconds later; a DDS participant created
# before that leaves the interface out of its locators and never discovers across the link (seen
# once node start-up got faster), so create() waits for UP, at most this long.
LINK_UP_TIMEOUT_S = 5.0


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=IP_TIMEOUT_S)
    if check and out.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {out.stderr.strip() or out.returncode}")
    return out


def list_namespaces() -> list[str]:
    """Names of the network namespaces (``ip netns list``)."""
    out = _ip("netns", "list", check=False)
    return [line.split()[0] for line in out.stdout.splitlines() if line.strip()]


def netns_available() -> tuple[bool, str]:
    """(True, "") when namespaces and veth pairs can be made here, else (False, why)."""
    if shutil.which("ip") is None:
        return False, "the ip command (iproute2) is not installed"
    if os.geteuid() != 0:
        return False, "network namespaces need root"
    probe = f"{PREFIX}probe{secrets.token_hex(2)}"
    try:
        out = _ip("netns", "add", probe, check=False)
        if out.returncode != 0:
            return False, f"ip netns add failed: {out.stderr.strip()}"
        veth = _ip(
            "-n", probe, "link", "add", "p0", "type", "veth", "peer", "name", "p1", check=False
        )
        if veth.returncode != 0:
            return False, f"cannot make a veth pair: {veth.stderr.strip()}"
        return True, ""
    finally:
        _ip("netns", "delete", probe, check=False)


def delete_leftovers() -> list[str]:
    """Delete the namespaces named as this module names them that no process uses any more
    (what an interrupted earlier run left); the names deleted."""
    gone = []
    for ns in list_namespaces():
        if NAME_RE.match(ns) and not _ip("netns", "pids", ns, check=False).stdout.split():
            _ip("netns", "delete", ns, check=False)
            gone.append(ns)
    return gone


@dataclass
class NetnsPair:
    """Namespaces ``a`` and ``b`` and the veth pair between them."""

    tag: str  # 6 hex digits
    subnet: int  # the x of 10.231.x.0/30

    @property
    def ns(self) -> dict[str, str]:
        return {"a": f"{PREFIX}{self.tag}a", "b": f"{PREFIX}{self.tag}b"}

    @property
    def veth(self) -> dict[str, str]:
        return {"a": f"{PREFIX}{self.tag}va", "b": f"{PREFIX}{self.tag}vb"}

    @property
    def addr(self) -> dict[str, str]:
        return {"a": f"10.231.{self.subnet}.1", "b": f"10.231.{self.subnet}.2"}

    @classmethod
    def create(cls, tag: str | None = None) -> "NetnsPair":
        """Make both namespaces, lo up, the veth pair with its /30 addresses, up. A failure
        half way deletes what was made."""
        tag = tag or secrets.token_hex(3)
        pair = cls(tag=tag, subnet=int(tag[:2], 16))
        pair.delete()  # leftovers of an earlier run with these names
        try:
            for side in "ab":
                _ip("netns", "add", pair.ns[side])
                _ip("-n", pair.ns[side], "link", "set", "lo", "up")
            _ip(
                "-n", pair.ns["a"], "link", "add", pair.veth["a"], "type", "veth",
                "peer", "name", pair.veth["b"], "netns", pair.ns["b"],
            )  # fmt: skip
            for side in "ab":
                dev = pair.veth[side]
                _ip("-n", pair.ns[side], "addr", "add", f"{pair.addr[side]}/30", "dev", dev)
                _ip("-n", pair.ns[side], "link", "set", dev, "up")
            pair.know_neighbours()
            pair.wait_up()
        except Exception:
            pair.delete()
            raise
        return pair

    def know_neighbours(self) -> None:
        """Each end knows the other's MAC for good (a permanent neighbour entry, as on a
        point-to-point cable): no ARP across the link (set again after each ``link("up")``).
        Without it the link's return waited,
        in 1 of 6 cuts here, for ARP's retransmission a second later (the first request, sent
        as the link came up, was lost; ``ip monitor neigh``: REACHABLE 1.000 s after UP) and
        the plant applied answers 1.00-1.10 s after the link's return instead of 0-13 ms: the
        kernel's wait, not the loop's."""
        mac = {}
        for side in "ab":
            out = _ip("-n", self.ns[side], "-o", "link", "show", self.veth[side]).stdout
            mac[side] = re.search(r"link/ether (\S+)", out).group(1)
        for side, other in (("a", "b"), ("b", "a")):
            _ip(
                "-n", self.ns[side], "neigh", "replace", self.addr[other], "lladdr", mac[other],
                "dev", self.veth[side], "nud", "permanent",
            )  # fmt: skip

    def command(self, side: str, argv: list[str]) -> list[str]:
        """``argv`` run inside namespace ``side``."""
        return ["ip", "netns", "exec", self.ns[side], *argv]

    def popen(self, side: str, argv: list[str], **kwargs) -> subprocess.Popen:
        """Start ``argv`` inside namespace ``side`` (kwargs: those of Popen, e.g. env)."""
        return subprocess.Popen(self.command(side, argv), **kwargs)

    def run(self, side: str, argv: list[str], **kwargs) -> subprocess.CompletedProcess:
        kwargs.setdefault("timeout", 60)
        return subprocess.run(self.command(side, argv), **kwargs)

    def link(self, state: str, side: str = "a") -> None:
        """Set the veth end of ``side`` down or up (down on one end cuts both directions)."""
        assert state in ("up", "down")
        _ip("-n", self.ns[side], "link", "set", self.veth[side], state)
        if state == "up":  # a device set down lost its neighbour entries, permanent ones too
            self.know_neighbours()

    def wait_up(self, timeout_s: float = LINK_UP_TIMEOUT_S, down_at_ns: int | None = None) -> int:
        """Until both veth ends are operationally UP (bounded; RuntimeError naming the states);
        when the link was last known not up (wall clock, ns; ``down_at_ns``: a time it was, as
        before ``link("up")``): its return is no earlier, so a delay measured from there is not
        shortened by the polling."""
        deadline = time.monotonic() + timeout_s
        not_up_ns = time.time_ns() if down_at_ns is None else down_at_ns
        while (states := {s: self.link_state(s) for s in "ab"}) != {"a": "UP", "b": "UP"}:
            if time.monotonic() > deadline:
                raise RuntimeError(f"veth not up after {timeout_s:g} s: {states}")
            not_up_ns = time.time_ns()
            time.sleep(0.01)
        return not_up_ns

    def link_state(self, side: str) -> str:
        """The operational state of the veth end of ``side`` (UP, DOWN, LOWERLAYERDOWN...)."""
        out = _ip("-n", self.ns[side], "-o", "link", "show", self.veth[side])
        m = re.search(r"state (\S+)", out.stdout)
        return m.group(1) if m else "?"

    def pids(self) -> list[int]:
        """Processes still inside either namespace."""
        found: list[int] = []
        for ns in self.ns.values():
            out = _ip("netns", "pids", ns, check=False)
            found += [int(p) for p in out.stdout.split() if p.isdigit()]
        return found

    def delete(self) -> None:
        """Delete both namespaces (the veth pair goes with them); no error if absent."""
        present = set(list_namespaces())
        for ns in self.ns.values():
            if ns in present:
                _ip("netns", "delete", ns, check=False)

    def exists(self) -> bool:
        return bool(set(self.ns.values()) & set(list_namespaces()))
