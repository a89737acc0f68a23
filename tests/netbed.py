"""Network hosts on one machine, for tests about the network: each host a Linux network
namespace with its own address, all joined by veth pairs to one bridge that lives in a
namespace of its own (the machine's own namespace is never touched).

    with Hosts(["router", "env-server", "miner-0"]) as hosts:
        hosts.spawn("router", "router", "--listen", f"tcp/{hosts.address('router')}:7447")
        hosts.cut("miner-0")   # its cable pulled: packets vanish, sockets stay open
        hosts.heal("miner-0")

The addresses come from 198.18.0.0/15, the range set aside for network benchmarks
(RFC 2544), so they cannot clash with a network the machine is on. Creating hosts
needs root and iproute2; :func:`unavailable` says why they cannot be made here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from typing import Any

SUBNET = "198.18.0"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def unavailable() -> str:
    """Why network hosts cannot be made on this machine ("" if they can)."""
    if shutil.which("ip") is None:
        return "iproute2's ip is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"moomdp-probe-{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"ip netns add failed: {exc.stderr.strip()}"
    _ip("netns", "del", probe)
    return ""


class Hosts:
    """Hosts ``names``, made on entry and removed on exit (with every process in them),
    also when the body fails."""

    def __init__(self, names: Sequence[str]) -> None:
        tag = f"mm{os.getpid() % 100000}"
        self.switch = f"{tag}-switch"
        self.netns = {name: f"{tag}-h{i}" for i, name in enumerate(names)}
        self.addresses = {name: f"{SUBNET}.{i + 1}" for i, name in enumerate(names)}
        self._ports = {name: f"{tag}p{i}" for i, name in enumerate(names)}  # bridge side
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> Hosts:
        try:
            _ip("netns", "add", self.switch)
            _ip("-n", self.switch, "link", "add", "br0", "type", "bridge")
            _ip("-n", self.switch, "link", "set", "br0", "up")
            for name, ns in self.netns.items():
                port = self._ports[name]
                _ip("netns", "add", ns)
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip(
                    "-n",
                    ns,
                    "link",
                    "add",
                    "eth0",
                    "type",
                    "veth",
                    "peer",
                    "name",
                    port,
                    "netns",
                    self.switch,
                )
                _ip("-n", ns, "addr", "add", f"{self.addresses[name]}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
                _ip("-n", self.switch, "link", "set", port, "master", "br0")
                _ip("-n", self.switch, "link", "set", port, "up")
        except BaseException:
            self._remove()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self._remove()

    def address(self, name: str) -> str:
        return self.addresses[name]

    def spawn(self, host: str, *args: str, **popen: Any) -> subprocess.Popen:
        """``moomdp ARGS`` as a process on ``host``, its output piped as text."""
        return self.run_on(host, [sys.executable, "-m", "moomdp", *args], **popen)

    def run_on(self, host: str, command: Sequence[str], **popen: Any) -> subprocess.Popen:
        """Any command as a process on ``host``."""
        popen.setdefault("stdout", subprocess.PIPE)
        popen.setdefault("stderr", subprocess.PIPE)
        proc = subprocess.Popen(["ip", "netns", "exec", self.netns[host], *command], text=True, **popen)
        self.procs.append(proc)
        return proc

    def cut(self, host: str) -> None:
        """Pull ``host``'s cable: its packets are lost from now on, its sockets stay open."""
        _ip("-n", self.switch, "link", "set", self._ports[host], "down")

    def heal(self, host: str) -> None:
        _ip("-n", self.switch, "link", "set", self._ports[host], "up")

    def _remove(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
        for proc in self.procs:
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                pass
        for ns in [*self.netns.values(), self.switch]:
            # a process that escaped Popen's kill (a grandchild) would keep the
            # namespace's interfaces alive: kill whatever is left in it
            pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), 9)
                except ProcessLookupError:
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        time.sleep(0.1)  # the kernel frees the veth pairs shortly after their namespaces
