"""`g2v gc`: which artifacts of a store nothing needs any more, and their removal.

Kept: every artifact of the current params' full DAG (whatever --until a run used), and every artifact a
running plan has claimed (g2v.engine.store.Store.claim), under whatever params. The whole decision and the
removal happen under the store lock, so no run can claim, and so start, in between.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from g2v.engine.plan import Plan
from g2v.engine.store import KEY_CHARS, Store


@dataclass
class Collection:
    removed: list[tuple[str, Path, int]] = field(default_factory=list)   # (stage, artifact, bytes)
    kept_claimed: int = 0
    damaged: list = field(default_factory=list)          # set aside earlier (paths or URLs); never removed


def collect(plan: Plan, remove: bool) -> Collection:
    """What the plan's params no longer reach; removed when `remove` (else only listed)."""
    store: Store = plan.store
    out = Collection(damaged=store.damaged())
    if not any(store.stored()):
        return out  # nothing to collect, and no reason to create a lock file in a new folder
    current = {(name, key[:KEY_CHARS]) for name, key in plan.artifacts}
    with store.store_lock():
        claimed = store.live_claims()
        for stage, art in store.stored():
            if (stage, art.name) in current:
                continue
            if (stage, art.name) in claimed:
                out.kept_claimed += 1
                continue
            out.removed.append((stage, art, store.artifact_bytes(art)))
            if remove:
                store.remove(art)
    return out
