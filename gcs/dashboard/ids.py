"""Lists of aircraft or group indices as text, for log lines and the dashboard (no rich: the controllers import it)."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["id_ranges"]


def id_ranges(ids: Iterable[int]) -> str:
    """``0-8, 12, 14-15`` for [0..8, 12, 14, 15] (sorted, duplicates dropped; ``-`` for none)."""
    order = sorted(set(ids))
    parts: list[str] = []
    k = 0
    while k < len(order):
        j = k
        while j + 1 < len(order) and order[j + 1] == order[j] + 1:
            j += 1
        parts.append(str(order[k]) if j == k else f"{order[k]}-{order[j]}")
        k = j + 1
    return ", ".join(parts) or "-"
