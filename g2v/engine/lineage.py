"""Which artifacts a trained model came from: the store's knowledge, for `g2v generate` and `g2v serve`.

The generation code (g2v/generation.py) takes folders; finding them (the last run's translator, or the one a
key prefix names, and every artifact behind it by the manifests' input keys) is the store's business, so it
lives here and in Store.find / Store.upstream, not in domain code.
"""
from __future__ import annotations

from pathlib import Path

from g2v.engine.store import Store

# The artifacts Generator.load and the corpus context read, behind one translator.
MODEL_STAGES = ("ingest", "preprocess", "dae", "vqvae", "chunk", "translator")


def resolve_models(store: Store, key: str | None = None) -> dict[str, Path]:
    """Artifact folders of the models behind one translator: the last run's, or the one a key prefix names
    (a translator or generate key). Every artifact found must still match its content hashes. The folders are
    on this machine (for a remote store, in its mirror: downloaded where missing)."""
    if key is None:
        pointed = store.latest_pointer("translator")
        manifest = store.manifest("translator", pointed) if pointed is not None else None
        if manifest is None or not store.check_dir(store.path("translator", pointed)).ok:
            raise FileNotFoundError(f"no trained translator in {store.location}: train one with "
                                    "`g2v run full-pipeline --until translator` (or the whole pipeline)")
    else:
        translator = store.find("translator", key)
        if translator is None and (gen := store.find("generate", key)) is not None:
            translator = store.find("translator", store.manifest("generate", gen.name)["inputs"]["translator"])
        if translator is None:
            raise FileNotFoundError(f"no single finished translator or generate artifact matches key '{key}' "
                                    f"in {store.location} (see `g2v artifacts`)")
        manifest = store.manifest("translator", translator.name)
    dirs = store.upstream("translator", manifest["key"])
    return {s: dirs[s] for s in MODEL_STAGES}
