"""Garbage-collector settings for the lockstep loops of both processes.

The loops allocate many small short-lived objects (decoded messages, records) while the
process holds a large, long-lived heap (numpy, scipy, pymavlink's dialect tables). With the
default thresholds a young-generation collection runs every 700 allocations and, every few
of those, walks the old heap too: measurable jitter per step. After start-up we move what
exists to the permanent generation (``gc.freeze``) and collect the young generation less
often; the loops create no reference cycles of their own, so memory stays flat.
"""

from __future__ import annotations

import gc

YOUNG_THRESHOLD = 20_000  # allocations between young collections (default 700)


def settle_after_startup() -> None:
    """Collect once, freeze the start-up heap, and space out young collections."""
    gc.collect()
    gc.freeze()
    _, older, oldest = gc.get_threshold()
    gc.set_threshold(YOUNG_THRESHOLD, older, oldest)
