"""Planted corpora: corpus specs, the generator that writes them, and (in `g2v.demo.relation`) their detector.

`generate_demo_corpus(out_dir, spec="trinity" | "studio")` writes a corpus whose trigger words each start
their own gesture; `g2v.demo.relation.planted_rate` later measures how often a system's motion shows the
planted gesture at those words, from the corpus's relation.json alone. The detector is not imported here on
purpose: ingest imports this package, and a change to the detector must rerun evaluate only.
"""
from g2v.demo.corpus import generate_demo_corpus

__all__ = ["generate_demo_corpus"]
