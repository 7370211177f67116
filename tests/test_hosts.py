"""Two hosts for real: two network namespaces joined by a veth pair, one launcher in each.

The plant and the recorder run in one namespace, the control services in the other; they
meet only through the two routers over the veth link, and the run must equal the one-host
run of the same file bit for bit.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from stack.security import router_password, router_user
from tests.helpers import ROOT, holostep, trajectory_hash, wait_for_line, with_test_lease

pytestmark = pytest.mark.slow  # two or three runs each: 14-24 s here

TWO = "tests/compose/two_hosts.yaml"
ADDRESS = {"plant": "10.77.0.1", "control": "10.77.0.2"}  # as in tests/compose/two_hosts.yaml


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


@pytest.fixture
def namespaces() -> Iterator[dict[str, str]]:
    """host name -> network namespace, with the host's address on its end of a veth pair."""
    if shutil.which("ip") is None:
        pytest.skip("no ip command (iproute2) to make network namespaces")
    tag = f"hs{os.getpid() % 100000}"
    ns = {"plant": f"{tag}a", "control": f"{tag}b"}
    made: list[str] = []
    try:
        for name in ns.values():
            res = _ip("netns", "add", name)
            if res.returncode != 0:
                pytest.skip(f"ip netns add not permitted here: {res.stderr.strip()}")
            made.append(name)
        veth = {"plant": f"{tag}va", "control": f"{tag}vb"}
        steps = [("link", "add", veth["plant"], "type", "veth", "peer", "name", veth["control"])]
        for host, name in ns.items():
            steps.append(("link", "set", veth[host], "netns", name))
        for host, name in ns.items():
            steps += [
                ("-n", name, "addr", "add", f"{ADDRESS[host]}/24", "dev", veth[host]),
                ("-n", name, "link", "set", veth[host], "up"),
                ("-n", name, "link", "set", "lo", "up"),
            ]
        for step in steps:
            res = _ip(*step)
            assert res.returncode == 0, f"ip {' '.join(step)}: {res.stderr}"
        yield ns
    finally:
        for name in made:
            leftover = _ip("netns", "pids", name).stdout.split()
            for pid in leftover:  # only what this test started can live in its namespaces
                with contextlib.suppress(ProcessLookupError):
                    os.kill(int(pid), 9)
            _ip("netns", "del", name)


def start_in(ns: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        ["ip", "netns", "exec", ns, sys.executable, "-m", "stack.cli", *with_test_lease(args)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def run_two_hosts(namespaces: dict[str, str], tmp: Path, reap: list, *extra: str) -> dict[str, tuple[int, str]]:
    procs = {
        host: start_in(ns, "up", TWO, "--host", host, *extra, "--run-dir", str(tmp / host))
        for host, ns in namespaces.items()
    }
    reap.extend(procs.values())
    return {host: (p.wait(timeout=120), p.stdout.read()) for host, p in procs.items()}


def test_two_hosts_equal_one_host(namespaces, tmp_path, reap):
    one = holostep("up", TWO, "--run-dir", str(tmp_path / "one"))
    assert one.returncode == 0, one.stdout[-3000:]
    reference = trajectory_hash(tmp_path / "one")

    result = run_two_hosts(namespaces, tmp_path, reap)
    for host, (rc, out) in result.items():
        assert rc == 0, f"{host}:\n{out[-3000:]}"
    plant_out, control_out = result["plant"][1], result["control"][1]
    assert "run started" in plant_out and "host plant starts the run" in control_out
    assert "run finished (ok)" in control_out
    assert trajectory_hash(tmp_path / "plant") == reference
    assert not (tmp_path / "control" / "summary.txt").exists()  # the recorder's host prints the summary
    ran = {host: set(json.loads((tmp_path / host / "processes.json").read_text())) for host in namespaces}
    assert ran["plant"] == {"recorder", "sim"}
    assert ran["control"] == {*(f"drive.{i}" for i in range(7)), "estimator", "supervisor"}
    print(f"one host {reference}, two hosts {trajectory_hash(tmp_path / 'plant')}")


PROBE = """
import json, sys, zenoh
from stack.session import config
tls = {k: json.loads(v) if v in ("true", "false") else v for k, v in (a.split("=", 1) for a in sys.argv[2:])}
try:
    zenoh.open(config("client", connect=[sys.argv[1]], extra=tls or None)).close()
    print("opened")
except zenoh.ZError:
    print("refused")
"""


def probe(ns: str, endpoint: str, *tls: str) -> str:
    res = subprocess.run(
        ["ip", "netns", "exec", ns, sys.executable, "-c", PROBE, endpoint, *tls],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return res.stdout.strip()


def test_two_hosts_secure_use_mtls(namespaces, tmp_path, reap):
    certs = tmp_path / "certs"
    made = holostep("certs", str(certs), *(f"{h}={a}" for h, a in ADDRESS.items()))
    assert made.returncode == 0, made.stderr
    assert (certs / "plant.key").stat().st_mode & 0o777 == 0o600
    longer = ["--set", "supervisor.duration_s=3.0"]  # time to probe the link while the run is on
    ref = holostep("run", TWO, *longer, "--inprocess", "--run-dir", str(tmp_path / "ref"))
    assert ref.returncode == 0, ref.stderr[-3000:]

    procs = {
        host: start_in(
            ns, "up", TWO, *longer, "--host", host, "--secure", "--certs", str(certs), "--run-dir", str(tmp_path / host)
        )
        for host, ns in namespaces.items()
    }
    reap.extend(procs.values())
    seen = wait_for_line(procs["plant"], "run started", timeout=90)
    # From the other host, the plant's router takes neither plain TCP, nor TLS without a client
    # certificate of the run's CA, nor the certificate without the router password; with both
    # it does (asked last: the router was still up for the refusals).
    link, tls = f"{ADDRESS['plant']}:7447", "transport/link/tls"
    ca = f"{tls}/root_ca_certificate={certs / 'ca.pem'}"
    own = [f"{tls}/connect_certificate={certs / 'control.pem'}", f"{tls}/connect_private_key={certs / 'control.key'}"]
    own.append(f"{tls}/enable_mtls=true")
    login = [f"transport/auth/usrpwd/user={router_user('control')}"]
    login.append(f"transport/auth/usrpwd/password={router_password(certs, 'control')}")
    probes = [
        probe(namespaces["control"], f"tcp/{link}"),
        probe(namespaces["control"], f"tls/{link}", ca),
        probe(namespaces["control"], f"tls/{link}", ca, *login),
        probe(namespaces["control"], f"tls/{link}", ca, *own),
        probe(namespaces["control"], f"tls/{link}", ca, *own, *login),
    ]
    plant_rest, _ = procs["plant"].communicate(timeout=120)
    control_out, _ = procs["control"].communicate(timeout=120)
    plant_out = "".join(seen) + plant_rest
    assert procs["plant"].returncode == 0, plant_out[-3000:]
    assert procs["control"].returncode == 0, control_out[-3000:]
    assert "run finished (ok)" in control_out
    for out in (plant_out, control_out):
        router_line = next(line for line in out.splitlines() if line.startswith("holostep: router"))
        assert ", secure" in router_line and "tls/" in router_line, router_line
    assert probes == ["refused", "refused", "refused", "refused", "opened"]
    assert trajectory_hash(tmp_path / "plant") == trajectory_hash(tmp_path / "ref")
    print(f"secure two hosts {trajectory_hash(tmp_path / 'plant')}, in-process {trajectory_hash(tmp_path / 'ref')}")
