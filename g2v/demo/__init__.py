"""The bundled demo corpus (the project's default data) and the detector for its planted relation.

`generate_demo_corpus` writes a Trinity-style corpus whose trigger words each start their own gesture;
`planted_rate` later measures how often a system's motion shows the planted gesture at those words.
"""
from g2v.demo.corpus import generate_demo_corpus
from g2v.demo.relation import classify_onsets, gesture_templates, planted_rate

__all__ = ["generate_demo_corpus", "classify_onsets", "gesture_templates", "planted_rate"]
