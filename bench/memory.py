"""Resident memory of the whole default set: the launcher (with its embedded router) and every
node process, sampled through a run of `holostep up`; the peak of the sum is the figure.

Both RSS (what each process holds, shared pages counted in each) and PSS (shared pages split
between the processes that share them, so the sum is the set's real footprint) from
/proc/<pid>/smaps_rollup. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "compose/step125.yaml"


def tree(root: int) -> list[int]:
    """The launcher and every process below it."""
    children: dict[int, list[int]] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            ppid = int(Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(d))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def rollup(pid: int) -> tuple[int, int]:
    """(RSS, PSS) in kB."""
    rss = pss = 0
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Rss:"):
                rss = int(line.split()[1])
            elif line.startswith("Pss:"):
                pss = int(line.split()[1])
    except OSError:
        pass
    return rss, pss


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("compose", nargs="?", default=str(COMPOSE))
    ap.add_argument("--every", type=float, default=0.5, help="sampling period, s")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "stack.cli", "up", args.compose, "--run-dir", str(Path(tmp) / "run")]
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        peak_rss = peak_pss = 0
        peak_procs = 0
        while proc.poll() is None:
            pids = tree(proc.pid)
            sizes = [rollup(p) for p in pids]
            rss, pss = sum(s[0] for s in sizes), sum(s[1] for s in sizes)
            if pss > peak_pss:
                peak_rss, peak_pss, peak_procs = max(peak_rss, rss), pss, len(pids)
            peak_rss = max(peak_rss, rss)
            time.sleep(args.every)
    print(
        json.dumps(
            {
                "compose": Path(args.compose).name,
                "exit": proc.returncode,
                "processes_at_peak": peak_procs,
                "peak_rss_mb": peak_rss / 1024,
                "peak_pss_mb": peak_pss / 1024,
            }
        )
    )


if __name__ == "__main__":
    main()
