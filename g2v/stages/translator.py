"""translator: the seq2seq model from the words of a window to its gesture tokens (paper, section III.D).

Reads:  chunk (windows.parquet, tokens.json: codebook size and chunk length, token_distances.npy for soft
        targets); params `translator` (+ the word-vector file for `fasttext:PATH`, by content).
Writes: model.pt       {"config", "state_dict"} of g2v.models.translator.Translator
        vocab.json     the word vocabulary (built on the training windows)
        curve.parquet  epoch, train_loss, val_loss, val_token_acc, val_bleu4
Early stopping and the kept epoch go by the free-running validation token accuracy (`translator.monitor`
when params.yaml has it, else val_token_acc), not the teacher-forced CE: on the demo corpus the CE is
lowest after 1-5 epochs, while the model still predicts the marginal token distribution, and that epoch
has not learned the trigger words (measured with a 16-code VQ-VAE: the trigger chunks' token right 6 % of
the time at the CE-best epoch, 47 % at the accuracy-best one).
Word vectors come from `translator.embedding`: glove-50d (shipped in a PyPI package), fasttext:PATH (.bin with
subword vectors, or .vec/.txt), or learned (trained from scratch); nothing is downloaded.
"""
from __future__ import annotations

import json

import numpy as np
import pandas as pd

from g2v import sizing
from g2v.models.translation import TranslatorWindow
from g2v.models.translator import TranslatorConfig
from g2v.text.vectors import load_vectors
from g2v.text.vocab import Vocab
from g2v.train.fit import save_trained
from g2v.train.translator import token_targets, train_translator


def windows_of(table: pd.DataFrame, split: str) -> list[TranslatorWindow]:
    rows = table[table["split"] == split]
    return [TranslatorWindow(list(r.words), [float(s) - float(r.start_s) for s in r.word_starts], list(r.tokens),
                             [float(e) - float(r.start_s) for e in r.word_ends])
            for r in rows.itertuples(index=False)]


def run(ctx) -> dict:
    p = ctx.params["translator"]
    table = pd.read_parquet(ctx.input("chunk", "windows"))
    facts = json.loads((ctx.input("chunk", "tokens")).read_text())
    train, val = windows_of(table, "train"), windows_of(table, "val")
    if not train or not val:
        raise ValueError(f"translator: {len(train)} training and {len(val)} validation windows; both splits "
                         "need windows with at least chunk.min_words words")
    n_tokens = int(facts["codebook_size"])
    vocab = Vocab.build((w.words for w in train), min_count=p["min_count"])
    vectors, found = load_vectors(p["embedding"], list(vocab.words), seed=p["seed"])
    config = TranslatorConfig(
        vocab_size=len(vocab), embed_dim=int(vectors.shape[1]), hidden=p["hidden"],
        encoder_layers=p["encoder_layers"], n_tokens=n_tokens, token_embed=p["token_embed"],
        decoder_layers=p["decoder_layers"], dropout=p["dropout"], first_token=p["first_token"],
        freeze_embeddings=not p["finetune_embeddings"], timing=p["timing"],
        n_chunks=len(train[0].tokens), chunk_seconds=float(facts["chunk_seconds"]))
    epochs = sizing.resolve(ctx, "translator", "epochs", p["epochs"],
                            sizing.epochs(len(train), sizing.TRANSLATOR_PASSES, 20, 200))
    model, curve, metrics = train_translator(
        train, val, vocab, vectors, config, epochs=epochs, batch_size=p["batch_size"], lr=p["lr"],
        teacher_forcing=p["teacher_forcing"], patience=p["patience"], seed=p["seed"], device=ctx.device,
        monitor=p["monitor"], progress=ctx.show_progress,
        targets=token_targets(np.load(ctx.input("chunk", "token_distances")), p["target_smoothing"])
        if p["target_smoothing"] > 0 else None)
    save_trained(ctx, model, config, curve)
    ctx.output("vocab").write_text(json.dumps(vocab.to_dict()))
    return {"train_windows": len(train), "val_windows": len(val), "vocab": len(vocab),
            "vectors_found": round(float(np.mean(found)), 4), **{k: float(v) for k, v in metrics.items()}}
