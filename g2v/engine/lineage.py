"""Which artifacts a trained model came from: the store's knowledge, for `g2v generate` and `g2v serve`.

The generation code (g2v/generation.py) takes folders; finding them (the last run's translator, or the one a
key prefix names, and every artifact behind it by the manifests' input keys) is the store's business, so it
lives here and in Store.find / Store.upstream, not in domain code.
"""
from __future__ import annotations

from pathlib import Path

from g2v.engine.store import Store, read_manifest

# The artifacts Generator.load and the corpus context read, behind one translator.
MODEL_STAGES = ("ingest", "preprocess", "dae", "vqvae", "chunk", "translator")


def resolve_models(store: Store, key: str | None = None) -> dict[str, Path]:
    """Artifact folders of the models behind one translator: the last run's, or the one a key prefix names
    (a translator or generate key). Every artifact found must still match its content hashes."""
    if key is None:
        link = store.latest("translator")
        if not link.exists() or not store.check_dir(link.resolve()).ok:
            raise FileNotFoundError(f"no trained translator in {store.root}: train one with "
                                    "`g2v run full-pipeline --until translator` (or the whole pipeline)")
        translator = link.resolve()
    else:
        translator = store.find("translator", key)
        if translator is None and (gen := store.find("generate", key)) is not None:
            translator = store.find("translator", read_manifest(gen)["inputs"]["translator"])
        if translator is None:
            raise FileNotFoundError(f"no single finished translator or generate artifact matches key '{key}' "
                                    f"in {store.root} (see `g2v artifacts`)")
    dirs = store.upstream("translator", read_manifest(translator)["key"])
    return {s: dirs[s] for s in MODEL_STAGES}
