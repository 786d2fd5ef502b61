"""A planted corpus spec: everything `generate_demo_corpus` needs to write one kind of corpus.

A spec is data: a rig (`g2v.demo.rig`), the planted gestures (`g2v.demo.gestures`), a lexicon with its
trigger words (`g2v.demo.grammar`), speech rhythm (`g2v.demo.timeline`), base motion (`g2v.demo.animate`),
the frame rate and the layout written. The built-in specs live in `g2v.demo.specs`: ``trinity`` (the
default demo) and ``studio`` (the planted benchmark of bench/quality.py).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from g2v.demo.animate import BaseMotion
from g2v.demo.gestures import Gesture
from g2v.demo.grammar import Lexicon
from g2v.demo.rig import Rig
from g2v.demo.timeline import Speech

# layout -> (motion folder, transcript folder, transcript suffix); the patterns g2v.corpus.LAYOUTS reads.
LAYOUTS: dict[str, tuple[str, str, str]] = {
    "trinity": ("Motion", "Transcripts", ".json"),
    "genea2022": ("bvh", "tsv", ".tsv"),
}

# Key poses keep every joint's middle Euler angle this far from the gimbal lock at +-90 degrees, so the
# matrices read back from the BVH convert to Euler angles and back without flips.
MAX_MIDDLE_DEGREES = 70.0


@dataclass(frozen=True)
class CorpusSpec:
    name: str
    description: str
    rig: Rig
    gestures: Mapping[str, Gesture]
    lexicon: Lexicon
    speech: Speech
    base: BaseMotion
    fps: float
    layout: str
    n_test: int = 2            # the last clips are named TestSeq001 ... (the default params' test split)

    def check(self) -> None:
        """Raise ValueError if the parts do not fit together (run by the registry on every built-in spec)."""
        self.lexicon.check()
        if self.layout not in LAYOUTS:
            raise ValueError(f"spec {self.name}: layout {self.layout!r} is not one of {sorted(LAYOUTS)}")
        planted = set(self.lexicon.triggers.values())
        if planted != set(self.gestures) or len(planted) != len(self.lexicon.triggers):
            raise ValueError(f"spec {self.name}: each trigger must start its own gesture; triggers "
                             f"{dict(self.lexicon.triggers)}, gestures {sorted(self.gestures)}")
        clash = planted & {m.name for m in self.base.spontaneous}
        if clash:
            raise ValueError(f"spec {self.name}: spontaneous movements named like planted gestures: {sorted(clash)}")
        joints = set(self.rig.names)
        named = set(self.base.sway) | set(self.base.beat_shape) | {j for p, _ in self.base.posture.values() for j in p}
        if named - joints:
            raise ValueError(f"spec {self.name}: base motion names unknown joints {sorted(named - joints)}")
        for g in list(self.gestures.values()) + list(self.base.spontaneous):
            for _, pose in g.absolute_keys(self.rig):
                unknown = sorted(set(pose) - joints)
                if unknown:
                    raise ValueError(f"spec {self.name}: gesture {g.name} moves unknown joints {unknown}")
                worst = max(abs(float(np.asarray(a)[1])) for a in pose.values())  # the middle channel
                if worst > MAX_MIDDLE_DEGREES:
                    raise ValueError(f"spec {self.name}: gesture {g.name} has a middle Euler angle of {worst} "
                                     f"degrees, beyond +-{MAX_MIDDLE_DEGREES}")

    @property
    def durations(self) -> dict[str, float]:
        return {name: g.seconds for name, g in self.gestures.items()}
