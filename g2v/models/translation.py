"""Using a trained translator (g2v.models.translator): windows of timed words in, gesture tokens out.

A window is a `TranslatorWindow`: the (normalised) words overlapping it, their start times in seconds relative
to the window start (negative for a word that began before it), and, in training data, its T gesture tokens
(T = config.n_chunks, 6 for 120-frame windows of 20-frame chunks). `encode_windows` pads windows into tensors;
`translate_windows` decodes windows independently, `translate_clip` covers a whole clip with a chain of them.

Training (g2v.train.translator) encodes its windows here too; generation, the generate stage and `g2v serve`
need only this module, never the training loop.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import torch

from g2v.models.batches import iterate_minibatches
from g2v.models.translator import GenerationContext, Translator, TranslatorConfig
from g2v.text.timing import ClipWords
from g2v.text.vocab import PAD, Vocab


@dataclass
class TranslatorWindow:
    words: list[str]
    starts: list[float]   # seconds from the window start, one per word
    tokens: list[int]     # the window's gesture tokens (may be empty when only translating)
    ends: list[float] | None = None  # seconds from the window start; None = words without duration


def as_window(item: Any) -> TranslatorWindow:
    """Accept a TranslatorWindow, a (words, starts, tokens[, ends]) tuple or a dict with those keys."""
    if isinstance(item, TranslatorWindow):
        return item
    if isinstance(item, dict):
        ends = item.get("ends")
        return TranslatorWindow(list(item["words"]), list(item["starts"]), list(item.get("tokens", [])),
                                None if ends is None else list(ends))
    words, starts, tokens, *rest = item
    return TranslatorWindow(list(words), list(starts), list(tokens), list(rest[0]) if rest else None)


@dataclass
class WindowTensors:
    words: torch.Tensor    # (N, L) int64, PAD-filled
    lengths: torch.Tensor  # (N,) int64
    times: torch.Tensor    # (N, L, 2) float32: word onset and end in chunks from the window start
    tokens: torch.Tensor | None  # (N, T) int64


    def batch(self, idx: torch.Tensor, device: torch.device) -> "WindowTensors":
        """Rows idx, trimmed to the longest window among them, on device."""
        lengths = self.lengths[idx]
        L = max(int(lengths.max()), 1)
        return WindowTensors(self.words[idx, :L].to(device), lengths.to(device),
                             self.times[idx, :L].to(device),
                             None if self.tokens is None else self.tokens[idx].to(device))


def encode_windows(windows: Sequence[TranslatorWindow], vocab: Vocab, config: TranslatorConfig,
                   with_tokens: bool = True, what: str = "window") -> WindowTensors:
    """Pad the windows into tensors, checking every window's shape and token range."""
    n = len(windows)
    L = max([len(w.words) for w in windows] + [1])
    words = torch.full((n, L), PAD, dtype=torch.int64)
    times = torch.zeros((n, L, 2), dtype=torch.float32)
    lengths = torch.zeros(n, dtype=torch.int64)
    tokens = torch.zeros((n, config.n_chunks), dtype=torch.int64) if with_tokens else None
    for i, w in enumerate(windows):
        if len(w.starts) != len(w.words):
            raise ValueError(f"{what} {i}: {len(w.words)} words but {len(w.starts)} start times")
        if w.ends is not None and len(w.ends) != len(w.words):
            raise ValueError(f"{what} {i}: {len(w.words)} words but {len(w.ends)} end times")
        k = len(w.words)
        lengths[i] = k
        if k:
            words[i, :k] = torch.tensor(vocab.encode(w.words), dtype=torch.int64)
            times[i, :k, 0] = torch.tensor(w.starts, dtype=torch.float32) / config.chunk_seconds
            times[i, :k, 1] = torch.tensor(w.starts if w.ends is None else w.ends,
                                           dtype=torch.float32) / config.chunk_seconds
        if tokens is not None:
            if len(w.tokens) != config.n_chunks:
                raise ValueError(f"{what} {i}: {len(w.tokens)} tokens, expected "
                                 f"config.n_chunks = {config.n_chunks}")
            t = torch.tensor(w.tokens, dtype=torch.int64)
            if (t < 0).any() or (t >= config.n_tokens).any():
                raise ValueError(f"{what} {i}: tokens must lie in [0, {config.n_tokens}), "
                                 f"got {w.tokens}")
            tokens[i] = t
    return WindowTensors(words, lengths, times, tokens)


def translate_windows(model: Translator, windows: Sequence[Any], vocab: Vocab, *,
                      first_tokens: Sequence[int] | None = None, strategy: str = "greedy",
                      temperature: float = 1.0, top_k: int = 0, seed: int = 0,
                      batch_size: int = 256) -> list[list[int]]:
    """Tokens (T = config.n_chunks each) for every window, decoded independently.


    In "given" mode token 0 comes from first_tokens, else from each window's own tokens[0].
    seed drives sampling (strategy="sample"); greedy decoding ignores it.
    """
    config = model.config
    wins = [as_window(w) for w in windows]
    if not wins:
        return []
    data = encode_windows(wins, vocab, config, with_tokens=False)
    if config.first_token == "given":
        if first_tokens is None:
            if any(not w.tokens for w in wins):
                raise ValueError('first_token="given": pass first_tokens or windows with tokens')
            first_tokens = [w.tokens[0] for w in wins]
        if len(first_tokens) != len(wins):
            raise ValueError(f"{len(first_tokens)} first tokens for {len(wins)} windows")
    first = None if first_tokens is None else torch.as_tensor(list(first_tokens), dtype=torch.int64)
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    out: list[list[int]] = []
    for idx in iterate_minibatches(len(wins), batch_size, shuffle=False):
        b = data.batch(idx, device)
        tokens = model.generate(b.words, b.lengths, config.n_chunks,
                                first_token=None if first is None else first[idx].to(device),
                                strategy=strategy, temperature=temperature, top_k=top_k,
                                generator=generator, times=b.times)
        out.extend(tokens.cpu().tolist())
    return out


def translate_clip(model: Translator, vocab: Vocab, words: Sequence[str], starts: Sequence[float],
                   ends: Sequence[float], n_chunks: int, *, first_token: int | None = None,
                   strategy: str = "greedy", temperature: float = 1.0, top_k: int = 0,
                   seed: int = 0) -> list[int]:
    """Tokens for a whole clip of n_chunks chunks from its timed words (seconds from the clip
    start; a word belongs to a window when it overlaps it, g2v.text.timing), covered by windows of T = config.n_chunks chunks with stride T - 1: each window's
    token 0 is the previous window's last token (GenerationContext). The first window's token 0
    is first_token in "given" mode (required there) and predicted in "predict" mode.
    """
    config = model.config
    T = config.n_chunks
    if not len(words) == len(starts) == len(ends):
        raise ValueError(f"{len(words)} words, {len(starts)} starts and {len(ends)} ends")
    if n_chunks < 1:
        return []
    if config.first_token == "given" and first_token is None:
        raise ValueError('first_token="given": pass the first token of the clip')
    if T < 2:
        raise ValueError("covering a clip needs windows of at least 2 tokens")
    clip = ClipWords(list(words), np.asarray(starts, dtype=float), np.asarray(ends, dtype=float))
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    context: GenerationContext | None = None
    first = None if first_token is None else torch.tensor([first_token], dtype=torch.int64)
    out: list[int] = []
    chunk0 = 0
    while True:
        t0 = chunk0 * config.chunk_seconds
        ws, ss, es = clip.overlapping(t0, t0 + T * config.chunk_seconds)
        window = TranslatorWindow(ws, [s - t0 for s in ss], [], [e - t0 for e in es])
        b = encode_windows([window], vocab, config, with_tokens=False).batch(torch.tensor([0]), device)
        tokens, context = model.generate(b.words, b.lengths, T,
                                         first_token=None if first is None else first.to(device),
                                         strategy=strategy, temperature=temperature, top_k=top_k,
                                         generator=generator, context=context,
                                         times=b.times, return_context=True)
        row = tokens[0].tolist()
        out.extend(row if not out else row[1:])  # token 0 repeats the previous window's last
        if len(out) >= n_chunks:
            return out[:n_chunks]
        chunk0 += T - 1
