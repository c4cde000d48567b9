"""Small run-folder helpers the learners' loops share: CSV rows that a resume cuts back to
its checkpoint, and the global RNG states a checkpoint carries."""

from __future__ import annotations

import csv
import os
import random
from pathlib import Path
from typing import Any


def append_rows(path: Path, fields: list[str], rows: list[dict[str, Any]]) -> None:
    """Append ``rows`` to the CSV ``path`` (its header written when it is new)."""
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        if new:
            writer.writeheader()
        writer.writerows(rows)


def truncate_rows(path: Path, frames: int) -> None:
    """Drop rows logged after ``frames`` (written after the last checkpoint, before a crash):
    a resumed run writes them again."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    header, body = rows[0], rows[1:]
    col = header.index("frames") if "frames" in header else 0
    kept = [r for r in body if int(float(r[col])) <= frames]
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as f:
        csv.writer(f).writerows([header, *kept])
    os.replace(tmp, path)


def rng_state() -> dict[str, Any]:
    """The torch, numpy and Python global RNG states."""
    import numpy as np
    import torch

    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    import numpy as np
    import torch

    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
