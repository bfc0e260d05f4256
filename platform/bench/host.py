"""What a benchmark figure depends on besides the code: the CPU, native bf16, and the host's load.

Timings here move with the machine (a CPU without AVX-512-BF16/AMX trains in float32, about 2.5x the
update's time: platform/learning/README.md) and with what else runs on it: on a virtual machine the
hypervisor's *steal* time (CPU the host gave to other guests) slows both sides of a ratio, but not
always alike. :class:`HostClock` reads /proc/stat around a benchmark so that its JSON says how busy the
machine was; where /proc/stat is missing (not Linux) the shares are left out.
"""

from __future__ import annotations

import os
from pathlib import Path

_STAT = Path("/proc/stat")


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo), or the platform's processor string."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform as stdlib_platform  # the re-exported standard module (platform/__init__.py)

    return stdlib_platform.processor() or "unknown"


def usable_cpus() -> int:
    """The cores this process may run on (its affinity where the OS tells it, else the machine's count)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def bf16_native() -> bool:
    """True where oneDNN runs bfloat16 natively (AVX-512-BF16 / AMX): model.precision=bf16 then applies."""
    import torch

    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def _cpu_times() -> list[int] | None:
    """The aggregate 'cpu' line of /proc/stat: user nice system idle iowait irq softirq steal (jiffies)."""
    try:
        first = _STAT.read_text().splitlines()[0].split()
    except (OSError, IndexError):
        return None
    if first[0] != "cpu" or len(first) < 9:
        return None
    return [int(v) for v in first[1:9]]


class HostClock:
    """Started at construction; :meth:`figures` gives the host's CPU shares since then."""

    def __init__(self) -> None:
        self._start = _cpu_times()
        self._load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None

    def figures(self) -> dict[str, float | int | str | bool]:
        """cpu_model, cpus, bf16_native, load_1min_at_start, and over the interval: host_busy_share
        (all guests' CPU of this machine's CPUs: ours and any other process's) and host_steal_share."""
        out: dict[str, float | int | str | bool] = {"cpu_model": cpu_model(), "cpus": os.cpu_count() or 1,
                                                   "bf16_native": bf16_native()}
        if self._load is not None:
            out["load_1min_at_start"] = round(self._load, 2)
        end = _cpu_times()
        if self._start is not None and end is not None:
            delta = [b - a for a, b in zip(self._start, end)]
            total = max(sum(delta), 1)
            idle = delta[3] + delta[4]
            out["host_busy_share"] = round((total - idle - delta[7]) / total, 3)
            out["host_steal_share"] = round(delta[7] / total, 3)
        return out
