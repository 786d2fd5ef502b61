"""How many torch threads a stage gets (`runtime.threads`, not part of any key).

Torch's intra-op threads spin on every core they are given: beside another busy process, or beside a second
stage (two Dask workers on one machine), two threads on a 2-core machine fight for the cores and run at a
third of their speed (bench/train.py: 75 chunks/s on 2 threads against 184 on 1 with one busy process beside
it). `auto` therefore gives a stage

    min(cores of the run // stages running at once on this machine, cores idle just before the stage starts)

and never fewer than one. "Cores of the run" is the process's CPU affinity, capped by a cgroup CPU quota
(containers); "idle" is measured from /proc/stat over a short sample (0.2 s, only before a stage that
computes, never for a cached one). A number sets the count outright.

The thread count can change a model's bytes (a sum split over two threads rounds differently), so every
artifact's manifest records the count it ran with (`runtime.threads`); set a number for bit-for-bit reruns.
Nothing here imports torch.
"""
from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

SAMPLE_SECONDS = 0.2


def run_cores() -> int:
    """CPUs this process may use: its affinity, capped by a cgroup v2/v1 CPU quota."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    quota = _cgroup_quota()
    if quota is not None:
        cores = min(cores, max(1, math.floor(quota + 0.5)))
    return max(1, cores)


def _cgroup_quota() -> float | None:
    try:
        text = Path("/sys/fs/cgroup/cpu.max").read_text().split()
        if text and text[0] != "max":
            return int(text[0]) / int(text[1])
    except (OSError, ValueError, IndexError):
        pass
    try:
        q = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_quota_us").read_text())
        p = int(Path("/sys/fs/cgroup/cpu/cpu.cfs_period_us").read_text())
        if q > 0 and p > 0:
            return q / p
    except (OSError, ValueError):
        pass
    return None


def _cpu_times() -> tuple[int, int] | None:
    """(idle, total) jiffies of all CPUs, or None where /proc/stat is not there."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu":
        return None
    values = [int(v) for v in fields[1:9]]  # user nice system idle iowait irq softirq steal
    return values[3] + values[4], sum(values)


def idle_cores(sample: float = SAMPLE_SECONDS) -> float | None:
    """How many of the machine's cores were idle over `sample` seconds (None where it cannot be told)."""
    a = _cpu_times()
    if a is None:
        return None
    time.sleep(sample)
    b = _cpu_times()
    if b is None or b[1] <= a[1]:
        return None
    share = (b[0] - a[0]) / (b[1] - a[1])
    return share * (os.cpu_count() or 1)


def choose_threads(spec, slots: int = 1, cores: int | None = None,
                   idle: float | None | str = "measure") -> tuple[int, str]:
    """(threads, the rule that chose them) for `runtime.threads` = spec ("auto" or a number) when `slots`
    stages share this machine's cores."""
    if spec != "auto":
        n = int(spec)
        return n, f"runtime.threads = {n}"
    cores = run_cores() if cores is None else cores
    slots = max(1, int(slots))
    share = max(1, cores // slots)
    if idle == "measure":
        idle = idle_cores()
    if idle is None:
        return share, f"auto: {cores} cores / {slots} at once"
    free = max(1, math.floor(idle + 0.5))
    n = max(1, min(share, free))
    return n, f"auto: min({cores} cores / {slots} at once, {idle:.1f} idle)"


def apply_threads(n: int) -> bool:
    """Sets torch's intra-op threads where torch is loaded (a stage that does not use it is not made to
    import it); True when set."""
    torch = sys.modules.get("torch")
    if torch is None:
        return False
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return True
