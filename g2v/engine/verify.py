"""`g2v verify`: every artifact's files re-read and compared with the hashes in its manifest.

Unlike the check a run makes (which trusts a file whose stat is unchanged since it was last found intact),
this reads every byte, so it also finds damage that left the stat alone (a failing disk). It only reports:
the next `g2v run` moves a damaged current artifact to .damaged/ and recomputes it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from g2v.engine.contents import Verdict
from g2v.engine.store import Store


@dataclass
class Checked:
    stage: str
    path: Path
    verdict: Verdict


def verify_store(store: Store, stage: str | None = None) -> list[Checked]:
    store.check_own()
    return [Checked(s, art, store.check_dir(art, full=True))
            for s, art in store.stored() if stage is None or s == stage]
