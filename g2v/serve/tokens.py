"""The translator's decoding for many utterances at once: `translate_clip`, batched over utterances.

`translate_clip` (g2v.models.translation) decodes one utterance as a chain of windows of T tokens, each window's
token 0 being the previous window's last; per window it runs the word encoder once and the decoder T steps, all
at batch size 1. At that size a step is a few dozen tiny torch calls whose cost is the calls, not the
arithmetic, so eight concurrent utterances decoded one by one cost eight times what they cost decoded together.

`BatchDecoder.tokens(jobs)` does what `translate_clip` does for each job, with the same model calls on stacked
rows:
- the windows of every job are laid out up front (a window's words do not depend on any token), and all of them
  go through the word encoder in one call;
- then window w of every job that has one is decoded together, step by step; a job's token 0 of window w > 0 is
  its own window w - 1's last token, as in `translate_clip`;
- each row's token is chosen by `choose_tokens` on that row alone, with that job's strategy, temperature, top-k
  and its own seeded generator, drawn in the order `translate_clip` draws them, so a job's random stream is the
  one it has alone.

So a job's tokens are `translate_clip`'s. Its logits can differ from the batch-of-one logits in the last bits
(a matrix product over stacked rows may sum in another order, padding to the longest window adds masked
positions): far below the gap between a model's top choices, which is what greedy choice and sampling read.
tests/test_serve.py compares the tokens and the logits.

Nothing here is imported by a pipeline stage: it is serving code, and editing it leaves every artifact key alone.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from g2v.models.translation import TranslatorWindow, encode_windows
from g2v.models.translator import EncodedWords, Translator, choose_tokens
from g2v.text.timing import ClipWords
from g2v.text.vocab import Vocab


@dataclass
class TokenJob:
    """One utterance's translation: what `translate_clip` takes."""
    words: list[str]
    starts: list[float]
    ends: list[float]
    n_chunks: int
    strategy: str = "greedy"
    temperature: float = 1.0
    top_k: int = 0
    seed: int = 0
    # Filled in by BatchDecoder.tokens: the windows laid out over the utterance.
    windows: list[TranslatorWindow] = field(default_factory=list, repr=False)


def n_windows(n_chunks: int, T: int) -> int:
    """Windows of T tokens, stride T - 1, that cover n_chunks tokens (translate_clip's loop)."""
    if n_chunks < 1:
        return 0
    return 1 + max(0, -(-(n_chunks - T) // (T - 1)))


def lay_out(job: TokenJob, T: int, chunk_seconds: float) -> list[TranslatorWindow]:
    """The windows translate_clip reads for this job: words overlapping each, times from its start."""
    if not len(job.words) == len(job.starts) == len(job.ends):
        raise ValueError(f"{len(job.words)} words, {len(job.starts)} starts and {len(job.ends)} ends")
    clip = ClipWords(list(job.words), np.asarray(job.starts, dtype=float), np.asarray(job.ends, dtype=float))
    out = []
    for w in range(n_windows(job.n_chunks, T)):
        t0 = w * (T - 1) * chunk_seconds
        ws, ss, es = clip.overlapping(t0, t0 + T * chunk_seconds)
        out.append(TranslatorWindow(ws, [s - t0 for s in ss], [], [e - t0 for e in es]))
    return out


class BatchDecoder:
    """A trained Translator (in eval mode, never switched) decoding lists of TokenJobs."""

    def __init__(self, model: Translator, vocab: Vocab, first_token: int | None = None):
        config = model.config
        if config.n_chunks < 2:
            raise ValueError("covering a clip needs windows of at least 2 tokens")
        if config.first_token == "given" and first_token is None:
            raise ValueError('first_token="given": pass the first token of every clip')
        if model.training:
            raise ValueError("BatchDecoder takes a model in eval mode (dropout off)")
        self.model = model
        self.vocab = vocab
        self.first_token = first_token if config.first_token == "given" else None
        self.device = next(model.parameters()).device

    def tokens(self, jobs: list[TokenJob], *, logits_out: list | None = None) -> list[list[int]]:
        """Each job's tokens, as translate_clip gives them. logits_out, a list: each job's (steps, K) logits
        are appended to it (for the tests)."""
        model, config = self.model, self.model.config
        T = config.n_chunks
        for job in jobs:
            if job.strategy not in ("greedy", "sample"):
                raise ValueError(f"strategy must be greedy or sample, got {job.strategy!r}")
            job.windows = lay_out(job, T, config.chunk_seconds)
        rows = [(j, w) for j, job in enumerate(jobs) for w in range(len(job.windows))]
        out: list[list[int]] = [[] for _ in jobs]
        steps: list[list[torch.Tensor]] = [[] for _ in jobs]
        if not rows:
            return out
        generators = [torch.Generator(device=self.device).manual_seed(job.seed) for job in jobs]
        with torch.inference_mode():
            b = encode_windows([jobs[j].windows[w] for j, w in rows], self.vocab, config, with_tokens=False)
            b = b.batch(torch.arange(len(rows)), self.device)
            enc = model.encode(b.words, b.lengths, b.times)
            hidden0 = model.initial_hidden(enc)                                   # (layers, R, H)
            row_of = {jw: r for r, jw in enumerate(rows)}
            last: dict[int, int] = {}                                             # job -> its last token
            for w in range(max(len(job.windows) for job in jobs)):
                active = [j for j, job in enumerate(jobs) if w < len(job.windows)]
                idx = torch.tensor([row_of[(j, w)] for j in active], dtype=torch.int64, device=self.device)
                sub = _rows(enc, idx)
                hidden = hidden0[:, idx].contiguous()
                forced = None
                if w > 0:
                    forced = [last[j] for j in active]
                elif self.first_token is not None:
                    forced = [self.first_token] * len(active)
                window = torch.empty((len(active), T), dtype=torch.int64, device=self.device)
                if config.first_token == "predict":
                    start = torch.full((len(active),), model.start_token, dtype=torch.int64, device=self.device)
                    logits, hidden = model.step(start, hidden, sub, 0)
                    self._keep(logits, active, steps, logits_out)
                    window[:, 0] = (torch.tensor(forced, dtype=torch.int64, device=self.device)
                                    if forced is not None else self._choose(logits, active, jobs, generators))
                else:
                    window[:, 0] = torch.tensor(forced, dtype=torch.int64, device=self.device)
                for t in range(1, T):
                    logits, hidden = model.step(window[:, t - 1], hidden, sub, t)
                    self._keep(logits, active, steps, logits_out)
                    window[:, t] = self._choose(logits, active, jobs, generators)
                for i, j in enumerate(active):
                    row = window[i].tolist()
                    out[j].extend(row if w == 0 else row[1:])
                    last[j] = row[-1]
        if logits_out is not None:
            logits_out.extend(torch.stack(s) for s in steps)
        return [o[:job.n_chunks] for o, job in zip(out, jobs)]

    @staticmethod
    def _choose(logits: torch.Tensor, active: list[int], jobs: list[TokenJob],
                generators: list[torch.Generator]) -> torch.Tensor:
        """Row i's token by choose_tokens on row i alone, with its job's settings and generator."""
        if all(jobs[j].strategy == "greedy" for j in active):
            return logits.argmax(dim=-1)
        return torch.cat([choose_tokens(logits[i:i + 1], jobs[j].strategy, jobs[j].temperature, jobs[j].top_k,
                                        generators[j]) for i, j in enumerate(active)])

    @staticmethod
    def _keep(logits: torch.Tensor, active: list[int], steps: list[list[torch.Tensor]], wanted) -> None:
        if wanted is not None:
            for i, j in enumerate(active):
                steps[j].append(logits[i].clone())


def _rows(enc: EncodedWords, idx: torch.Tensor) -> EncodedWords:
    """The encoder output of some windows (rows idx), trimmed to the longest of them."""
    mask = enc.mask[idx]
    L = max(int(mask.sum(dim=1).max()), 1)
    return EncodedWords(enc.values[idx, :L], enc.keys[idx, :L], mask[:, :L], enc.summary[idx],
                        None if enc.times is None else enc.times[idx, :L])
