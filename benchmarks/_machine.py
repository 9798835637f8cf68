"""Machine description shared by the benchmark scripts (not a benchmark itself)."""

from __future__ import annotations

import platform


def cpu_model(default: str | None = None) -> str:
    """The CPU model from /proc/cpuinfo (`default`, else `platform.processor()`, if unreadable)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() if default is None else default
