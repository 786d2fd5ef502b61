"""The text baseline "BT" (Yoon et al., ICRA 2019): words -> poses, regressed frame by frame.

Same word encoder (bidirectional GRU over word vectors) and Bahdanau attention as the translator
(g2v.models.translator), but the decoder emits a pose vector (pose_dim, 135 standardised values)
per frame instead of a gesture token.

A sample is a window of n_frames frames (30) whose first n_seed frames (10) are given as seed
poses. Step convention (exact): output[:, 0] is a copy of seed[:, 0]; step t = 1..n_frames-1 is
fed the pose of frame t-1 (the seed pose while t-1 < n_seed, afterwards the model's own output
for frame t-1) and emits frame t. Frames 1..n_seed-1 are therefore predictions of the (known)
seed frames from the teacher-forced seed, and n_seed..n_frames-1 are free-running generation.

Decoder step: attention with the top layer of the previous hidden state as query ->
ReLU(Linear([previous pose; context])) -> GRU -> Linear([GRU output; context]) -> pose.
The loss weights live here so a saved model records what it was trained with; the loss itself is
in g2v.train.bt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import torch
from torch import nn

from g2v.models.translator import AdditiveAttention, WordEncoder
from g2v.text.timing import ClipWords
from g2v.text.vocab import PAD, Vocab

CONTINUITY_MODES = ("velocity", "smoothness")


@dataclass
class BTConfig:
    vocab_size: int
    embed_dim: int = 300
    hidden: int = 200
    encoder_layers: int = 2
    decoder_layers: int = 2
    pose_dim: int = 135
    n_frames: int = 30            # frames per window
    n_seed: int = 10              # leading frames given as seed poses (stride = n_frames - n_seed)
    dropout: float = 0.1
    freeze_embeddings: bool = False
    loss_l1: float = 5.0          # weight of L1(prediction, target)
    loss_continuity: float = 0.1  # weight of the continuity term (see `continuity`)
    loss_variance: float = 0.5    # weight of the (subtracted) motion-variance term
    # "velocity": L1 between predicted and target frame differences;
    # "smoothness": L1 of the predicted frame differences alone (the released baseline).
    continuity: str = "velocity"

    def __post_init__(self) -> None:
        for name in ("vocab_size", "embed_dim", "hidden", "encoder_layers", "decoder_layers",
                     "pose_dim", "n_frames", "n_seed"):
            if getattr(self, name) < 1:
                raise ValueError(f"BTConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.vocab_size < 2:
            raise ValueError(f"BTConfig.vocab_size must cover PAD and UNK, got {self.vocab_size}")
        if self.n_seed >= self.n_frames:
            raise ValueError(f"BTConfig.n_seed ({self.n_seed}) must be < n_frames ({self.n_frames})")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"BTConfig.dropout must be in [0, 1), got {self.dropout}")
        if self.continuity not in CONTINUITY_MODES:
            raise ValueError(f"BTConfig.continuity must be one of {CONTINUITY_MODES}, "
                             f"got {self.continuity!r}")
        for name in ("loss_l1", "loss_continuity", "loss_variance"):
            if getattr(self, name) < 0:
                raise ValueError(f"BTConfig.{name} must be >= 0, got {getattr(self, name)}")

    @property
    def stride(self) -> int:
        return self.n_frames - self.n_seed


class BT(nn.Module):
    def __init__(self, config: BTConfig):
        super().__init__()
        self.config = config
        c = config
        self.encoder = WordEncoder(c.vocab_size, c.embed_dim, c.hidden, c.encoder_layers,
                                   c.dropout, c.freeze_embeddings)
        enc_dim = self.encoder.out_dim
        self.bridge = nn.Linear(enc_dim, c.decoder_layers * c.hidden)
        self.attention = AdditiveAttention(c.hidden, enc_dim, c.hidden)
        self.pre = nn.Sequential(nn.Linear(c.pose_dim + enc_dim, c.hidden), nn.ReLU(),
                                 nn.Dropout(c.dropout))
        self.gru = nn.GRU(c.hidden, c.hidden, c.decoder_layers, batch_first=True,
                          dropout=c.dropout if c.decoder_layers > 1 else 0.0)
        self.head = nn.Linear(c.hidden + enc_dim, c.pose_dim)

    def load_word_vectors(self, vectors: np.ndarray | torch.Tensor) -> None:
        self.encoder.load_vectors(vectors)

    def forward(self, words: torch.Tensor, lengths: torch.Tensor, seed: torch.Tensor,
                n_frames: int | None = None) -> torch.Tensor:
        """words (B, L), lengths (B,), seed (B, S, P) -> poses (B, n_frames, P)."""
        c = self.config
        n_frames = c.n_frames if n_frames is None else n_frames
        B, S, P = seed.shape
        if P != c.pose_dim or S < 1:
            raise ValueError(f"seed must have shape (B, S >= 1, {c.pose_dim}), got {tuple(seed.shape)}")
        values, mask, summary = self.encoder(words, lengths)
        keys = self.attention.keys(values)
        hidden = torch.tanh(self.bridge(summary))  # (B, layers * H)
        hidden = hidden.view(B, c.decoder_layers, c.hidden).transpose(0, 1).contiguous()
        frames = [seed[:, 0]]
        for t in range(1, n_frames):
            prev = seed[:, t - 1] if t - 1 < S else frames[t - 1]  # (B, P)
            context, _ = self.attention(hidden[-1], keys, values, mask)  # (B, 2H)
            x = self.pre(torch.cat([prev, context], dim=-1))  # (B, H)
            out, hidden = self.gru(x[:, None, :], hidden)  # (B, 1, H)
            frames.append(self.head(torch.cat([out[:, 0], context], dim=-1)))  # (B, P)
        return torch.stack(frames, dim=1)  # (B, n_frames, P)


# --- inference: a whole clip's poses from its timed words (the baseline_bt stage after training) ---

def clip_words(words: Sequence[str], starts: Sequence[float], ends: Sequence[float]) -> ClipWords:
    if not len(words) == len(starts) == len(ends):
        raise ValueError(f"{len(words)} words, {len(starts)} starts and {len(ends)} ends")
    return ClipWords(list(words), np.asarray(starts, dtype=float), np.asarray(ends, dtype=float))


def encode_words(word_lists: Sequence[Sequence[str]], vocab: Vocab) -> tuple[torch.Tensor, torch.Tensor]:
    L = max([len(w) for w in word_lists] + [1])
    words = torch.full((len(word_lists), L), PAD, dtype=torch.int64)
    lengths = torch.tensor([len(w) for w in word_lists], dtype=torch.int64)
    for i, w in enumerate(word_lists):
        if w:
            words[i, :len(w)] = torch.tensor(vocab.encode(w), dtype=torch.int64)
    return words, lengths


@torch.no_grad()
def generate_bt(model: BT, vocab: Vocab, words: Sequence[str], starts: Sequence[float],
                ends: Sequence[float], n_frames: int, seed_pose: np.ndarray,
                fps: float = 20.0) -> np.ndarray:
    """Poses (n_frames, pose_dim) for a clip from its timed words (seconds from the clip start).


    seed_pose (pose_dim,): the pose the first window starts from (the mean pose; zeros on
    standardised data). See the module docstring for windows and cross-fading.
    """
    c = model.config
    clip = clip_words(words, starts, ends)
    seed_pose = np.asarray(seed_pose, dtype=np.float32)
    if seed_pose.shape != (c.pose_dim,):
        raise ValueError(f"seed_pose must have shape ({c.pose_dim},), got {seed_pose.shape}")
    if n_frames < 0 or fps <= 0:
        raise ValueError(f"need n_frames >= 0 and fps > 0, got {n_frames} and {fps}")
    if n_frames == 0:
        return np.zeros((0, c.pose_dim), dtype=np.float32)
    S, N, stride = c.n_seed, c.n_frames, c.stride
    n_windows = max(1, math.ceil((n_frames - S) / stride))
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    out = torch.empty((n_windows * stride + S, c.pose_dim), device=device)
    out[:S] = torch.as_tensor(seed_pose, device=device)
    fade = (torch.arange(1, S + 1, device=device, dtype=torch.float32) / (S + 1))[:, None]  # (S, 1)
    try:
        for k in range(n_windows):
            f0 = k * stride
            ws, _, _ = clip.overlapping(f0 / fps, (f0 + N) / fps)
            w, lengths = encode_words([ws], vocab)
            seed = out[f0:f0 + S][None]  # (1, S, P)
            pred = model(w.to(device), lengths.to(device), seed)[0]  # (N, P)
            out[f0:f0 + S] = (1 - fade) * out[f0:f0 + S] + fade * pred[:S]
            out[f0 + S:f0 + N] = pred[S:]
    finally:
        model.train(was_training)
    return out[:n_frames].cpu().numpy()
