"""What the machine has to give: free memory, and the refusal of a job that would not fit.

Shared by the solver (``inversion.checks.check_memory``) and the simulator
(``simulation.simulate.check_steps``): neither depends on the other for it.
"""
from __future__ import annotations

from .errors import MemoryLimitError

#: refuse above this fraction of the free memory
MEMORY_FRACTION = 0.9


def available_memory() -> int | None:
    """Bytes of memory free for a new allocation (Linux MemAvailable), or None."""
    try:
        with open('/proc/meminfo') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def refuse_beyond_free_memory(what: str, need: float, detail: str, advice: str):
    """MemoryLimitError '<what> needs about X GiB (<detail>), more than the Y GiB free:
    <advice>' where ``need`` bytes exceed MEMORY_FRACTION of the free memory; nothing
    where they fit or the free memory is unknown."""
    free = available_memory()
    if free is None or need <= MEMORY_FRACTION * free:
        return
    raise MemoryLimitError(f'{what} needs about {need / 2 ** 30:.3g} GiB ({detail}), more '
                           f'than the {free / 2 ** 30:.3g} GiB free: {advice}')
