"""relation.json's version and its check: what a planted corpus must carry for the detector.

Kept apart from the detector (`g2v.demo.relation`) so that ingest, which checks a corpus folder's
relation.json, does not depend on the detector's code: recalibrating the detector reruns evaluate only.
The schema itself is documented in `g2v.demo.corpus`, which writes the file.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

from g2v.motion.skeleton import CANONICAL_JOINTS

RELATION_VERSION = 2

_REQUIRED = ("rig", "triggers", "gestures", "events")


def check_relation(relation: Mapping, clips: Sequence[str] | None = None) -> None:
    """Raise ValueError unless `relation` is a version-2 relation.json (and, given `clips`, names only those)."""
    version = relation.get("version") if isinstance(relation, Mapping) else None
    if version == 1:
        raise ValueError("relation.json is version 1 (written by g2v before corpus specs): it lacks the gesture "
                         "key poses and rig the detector now reads; regenerate the corpus with "
                         "g2v.demo.generate_demo_corpus")
    if version != RELATION_VERSION:
        raise ValueError(f"relation.json: expected version {RELATION_VERSION}, got {version!r}")
    missing = [k for k in _REQUIRED if k not in relation]
    if missing:
        raise ValueError(f"relation.json lacks {missing}")
    canonical = relation["rig"].get("canonical", {})
    if sorted(canonical) != sorted(CANONICAL_JOINTS):
        raise ValueError(f"relation.json: rig.canonical must name the 15 canonical joints, got {sorted(canonical)}")
    gestures = relation["gestures"]
    for word, g in relation["triggers"].items():
        if g not in gestures:
            raise ValueError(f"relation.json: trigger {word!r} starts gesture {g!r}, which it does not define")
    for e in relation["events"]:
        if e.get("gesture") not in gestures or not e.get("end", 0) > e.get("start", 0):
            raise ValueError(f"relation.json: bad event {e}")
    if clips is not None:
        unknown = sorted({e["clip"] for e in relation["events"]} - set(clips))
        if unknown:
            raise ValueError(f"relation.json names clips the corpus does not have: {unknown[:5]}"
                             f"{' ...' if len(unknown) > 5 else ''}")
