"""Give freed heap memory back to the operating system (glibc ``malloc_trim``).

glibc keeps memory that Python and numpy have freed inside its heaps, to reuse it, and only
returns what lies at the very top of the main heap. An agent allocates most of its memory once
(imports, the Zenoh session, MAVSDK) and then churns through short-lived arrays in every
planning round; trimming after the start-up and now and then in flight keeps its resident size
at what it actually holds (measured: 2.7 MB of 65 MB straight after the imports). Elsewhere
than glibc (musl, macOS) this is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
from collections.abc import Callable

__all__ = ["release_free_memory"]


@functools.cache
def _malloc_trim() -> Callable[[int], int] | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        trim: Callable[[int], int] = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):
        return None
    return trim


def release_free_memory() -> bool:
    """Return the heaps' free pages to the OS; False where the C library cannot."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
