"""Algorithm 1 of the paper: timed words -> gesture tokens -> VQ-VAE decoder -> DAE decoder -> poses.

Shared by the generate stage, `g2v generate --text` and bench/generate.py. `Generator.load` gathers the trained
models of one pipeline run; `Generator.motion` turns one utterance into smoothed rotations of the 15 joints.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from g2v.models.checkpoint import load_model
from g2v.models.latents import decode_frames, load_frame_codec
from g2v.models.translation import translate_clip
from g2v.models.translator import Translator, TranslatorConfig
from g2v.models.vqvae import VQVAE, VQVAEConfig
from g2v.motion.canonical import rotations_from_features
from g2v.motion.rotations import project_to_so3
from g2v.motion.smooth import smooth_rotations
from g2v.motion.standardise import Standardiser
from g2v.tables import read_vectors
from g2v.text.vocab import Vocab


@dataclass
class Timings:
    """Seconds per step of the last call, for the benchmark."""
    translate: float = 0.0
    decode: float = 0.0
    smooth: float = 0.0


@dataclass
class Generator:
    translator: Translator
    vocab: Vocab
    vqvae: VQVAE
    codec: object                   # the DAE, or None without one (the "without DAE" ablation)
    standardiser: Standardiser
    fps: float
    chunk_len: int
    first_token: int                # for first_token="given": the most frequent training token
    retrieval: dict[int, np.ndarray] | None = None   # token -> (k, n, 135) real training chunks
    timings: Timings = field(default_factory=Timings)
    # clip -> its mean root position, read once: re-reading the motion table was a tenth of a warm call.
    root_positions: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def load(cls, preprocess: Path, dae: Path, vqvae: Path, chunk: Path, translator: Path,
             fps: float, retrieval: bool = False) -> "Generator":
        model = load_model(translator / "model.pt", Translator, TranslatorConfig)
        model.eval()
        vocab = Vocab.from_dict(json.loads((translator / "vocab.json").read_text()), translator / "vocab.json")
        vq = load_model(vqvae / "model.pt", VQVAE, VQVAEConfig)
        vq.eval()
        chunks = pd.read_parquet(chunk / "chunks.parquet", columns=["clip", "split", "start_frame", "token"])
        train = chunks[chunks["split"] == "train"]
        first = int(train["token"].mode().iloc[0]) if len(train) else 0
        bank = _retrieval_bank(preprocess, train, vq.config.chunk_len) if retrieval else None
        return cls(model, vocab, vq, load_frame_codec(dae), Standardiser.load(preprocess / "standardiser.npz"),
                   fps, vq.config.chunk_len, first, bank)

    def tokens(self, words: list[str], starts: list[float], ends: list[float], n_chunks: int, *,
               strategy: str = "greedy", temperature: float = 1.0, top_k: int = 0, seed: int = 0) -> list[int]:
        t0 = time.perf_counter()
        with torch.no_grad():
            out = translate_clip(self.translator, self.vocab, words, starts, ends, n_chunks,
                                 first_token=self.first_token if self.translator.config.first_token == "given"
                                 else None, strategy=strategy, temperature=temperature, top_k=top_k, seed=seed)
        self.timings.translate = time.perf_counter() - t0
        return out

    def decode(self, tokens: list[int], n_frames: int, *, seed: int = 0) -> np.ndarray:
        """Tokens -> un-standardised 135-D frames (n_frames, 135), before smoothing."""
        t0 = time.perf_counter()
        if self.retrieval is not None:
            x = self._retrieve(tokens, seed)
        else:
            with torch.no_grad():
                z = self.vqvae.decode_tokens(torch.as_tensor(tokens, dtype=torch.int64))  # (N, n, D)
            z = z.reshape(-1, z.shape[-1]).numpy()                                       # (N*n, D)
            x = decode_frames(self.codec, z)                                               # (N*n, 135)
        x = self.standardiser.invert(x[:n_frames])
        self.timings.decode = time.perf_counter() - t0
        return x

    def _retrieve(self, tokens: list[int], seed: int) -> np.ndarray:
        """The released code's decoding: a real training chunk of each token (standardised, posture-centred).

        The first token's chunk is drawn at random (seeded); after that, of a token's training chunks the one
        whose first frame lies nearest the last frame so far is taken, so that consecutive chunks join without
        a jump wherever the token allows it (the released code draws every chunk at random).
        """
        rng = np.random.default_rng(seed)
        pieces: list[np.ndarray] = []
        for t in tokens:
            bank = self.retrieval.get(int(t))
            if bank is None:  # a token no training chunk has: decode it instead
                with torch.no_grad():
                    z = self.vqvae.decode_tokens(torch.tensor([int(t)]))[0].numpy()
                pieces.append(decode_frames(self.codec, z))
            elif not pieces:
                pieces.append(bank[rng.integers(len(bank))])
            else:
                gap = ((bank[:, 0] - pieces[-1][-1]) ** 2).sum(axis=-1)  # (k,)
                pieces.append(bank[int(np.argmin(gap))])
        return np.concatenate(pieces)

    def motion(self, words: list[str], starts: list[float], ends: list[float], n_frames: int, *,
               gen: dict, seed: int = 0) -> tuple[list[int], np.ndarray]:
        """One utterance: tokens and smoothed rotations (n_frames, 15, 3, 3)."""
        n_chunks = -(-n_frames // self.chunk_len)
        tokens = self.tokens(words, starts, ends, n_chunks, strategy=gen["strategy"],
                             temperature=gen["temperature"], top_k=gen["top_k"], seed=seed)
        x = self.decode(tokens, n_frames, seed=seed)
        t0 = time.perf_counter()
        R = project_to_so3(rotations_from_features(x))
        R = smooth_rotations(R, self.chunk_len, gen["boundary_frames"], gen["savgol_window"], gen["savgol_order"])
        self.timings.smooth = time.perf_counter() - t0
        return tokens, R


def _retrieval_bank(preprocess: Path, train_chunks: pd.DataFrame, n: int) -> dict[int, np.ndarray]:
    meta, x = read_vectors(preprocess / "frames.parquet", "centred")
    start_of = {clip: int(i) for clip, i in meta.groupby("clip").indices.items() for i in [i[0]]}
    bank: dict[int, list[np.ndarray]] = {}
    for r in train_chunks.itertuples(index=False):
        s = start_of[r.clip] + int(r.start_frame)
        bank.setdefault(int(r.token), []).append(x[s:s + n])
    return {t: np.stack(v) for t, v in bank.items()}


def timed_words(text: str, speaking_rate: float) -> tuple[list[str], list[float], list[float], float]:
    """Plain text -> normalised words at a steady rate (words per second); returns the duration too."""
    from g2v.text.normalise import normalise_word

    words = [p for w in text.split() for p in normalise_word(w).split()]
    step = 1.0 / speaking_rate
    starts = [i * step for i in range(len(words))]
    ends = [s + step * 0.9 for s in starts]
    return words, starts, ends, len(words) * step + 0.5


def transcript_duration(ends: list[float]) -> float:
    """How long the motion of timed words lasts: half a second past the last word's end."""
    return (max(ends) if len(ends) else 0.0) + 0.5


def reference_clip(corpus) -> str:
    """The clip whose skeleton (and mean root position) an utterance's BVH uses: the first test clip."""
    return (corpus.test_clips() or sorted(corpus.clips))[0]


def utterance_motion(gen: Generator, words: list[str], starts: list[float], ends: list[float], duration: float,
                     params: dict) -> tuple[list[int], np.ndarray]:
    """One utterance of `duration` seconds -> its tokens and rotations (n_frames, 15, 3, 3) at gen.fps, seeded
    by params["seed"]; `params` is a generate section. `g2v generate` and `g2v serve` both come through here."""
    n_frames = max(1, int(round(duration * gen.fps)))
    return gen.motion(words, starts, ends, n_frames, gen=params, seed=params["seed"])


def utterance_to_bvh(gen: Generator, corpus, words: list[str], starts: list[float], ends: list[float],
                     duration: float, out: Path, params: dict, clip: str | None = None) -> dict:
    """One utterance -> a BVH in the corpus skeleton (that of `clip`, by default the first test clip)."""
    from g2v.motion.bvh import write_bvh
    from g2v.systems import bvh_values

    clip = clip or reference_clip(corpus)
    info = corpus.clip(clip)
    tokens, R = utterance_motion(gen, words, starts, ends, duration, params)
    n_frames = len(R)
    t0 = time.perf_counter()
    if clip not in gen.root_positions:
        gen.root_positions[clip] = corpus.mean_root_position(clip)
    write_bvh(out, info.skeleton, 1.0 / gen.fps, bvh_values(info, R, gen.root_positions[clip]))
    write_seconds = time.perf_counter() - t0
    return {"frames": n_frames, "seconds": n_frames / gen.fps, "tokens": tokens, "write": write_seconds}
