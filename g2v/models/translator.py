"""Words -> gesture tokens: the seq2seq translator of Gesture2Vec (Sec. III-D, Fig. 1(d)).

Encoder: word embedding (initialised from pre-trained vectors) -> bidirectional GRU
(`encoder_layers` layers); each word's state is the concatenation of both directions (2H).
Optionally (`word_chunk_index`) an embedding of the chunk of the window each word starts in is
concatenated to its word vector, so the decoder can tell which words belong to which token.

Attention: Bahdanau additive, score_j = v^T tanh(W_h h + W_e e_j) with h the top layer of the
decoder's previous hidden state; padding positions get score -inf, so padding never changes
the output.

Decoder: a GRU over [embedding of the previous token; attention context], initialised by
tanh(Linear) of the encoder's top-layer final states (forward and backward); logits over the
n_tokens codebook entries come from Linear([GRU output; context]).

Step convention (exact). A window has T tokens tokens[:, 0..T-1].
- first_token="predict": step 0 is fed the START symbol (index n_tokens of the token embedding)
  and predicts tokens[:, 0]; step t > 0 is fed token t-1. All T steps are scored.
- first_token="given" (the released code): tokens[:, 0] is an input, never predicted. The first
  decoder step (t = 1) is fed tokens[:, 0] and predicts tokens[:, 1]. `forward` still returns
  (B, T, K) logits so positions line up with `tokens`: logits[:, 0] is a constant placeholder
  (0 at tokens[:, 0], -1e4 elsewhere, no gradient), so argmax(logits) reproduces the given token.
  Only steps 1..T-1 are scored (`first_scored_step` = 1; `sequence_loss` does this).

Teacher forcing: with probability teacher_forcing_ratio (drawn per sequence and step) a step is
fed the true previous token, otherwise the argmax of the previous step's logits.

Carrying across windows (`GenerationContext`): the previous window's last token becomes token 0
of the next window, which therefore starts at that token's chunk (consecutive windows overlap by
one chunk, stride T-1). In "given" mode that token is exactly the given first token the model was
trained with; in "predict" mode step 0 is still run from START (to set the decoder state as in
training) but its choice is replaced by the carried token. The decoder's hidden state is not
carried: the decoder is only ever trained from the encoder bridge of its own window, and a state
carried over from another window's words is one it has never seen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from g2v.text.vocab import PAD

FIRST_TOKEN_MODES = ("given", "predict")
TIMINGS = ("relative", "chunk", "none")
STRATEGIES = ("greedy", "sample")
PLACEHOLDER_LOGIT = -1e4


@dataclass
class TranslatorConfig:
    vocab_size: int
    embed_dim: int = 300          # word vector size (FastText crawl-300d in the paper)
    hidden: int = 200             # GRU hidden size, encoder and decoder
    encoder_layers: int = 2
    n_tokens: int = 512           # gesture codebook size K
    token_embed: int = 200
    decoder_layers: int = 2
    dropout: float = 0.5          # on the token embedding and between GRU layers (released: 0.5)
    first_token: str = "given"    # "given" (released code) | "predict" (from a START symbol)
    freeze_embeddings: bool = False
    timing: str = "relative"      # how word times reach the model: relative | chunk | none (paper)
    time_bumps: int = 21          # relative timing: Gaussian bumps over (onset - chunk start)
    n_chunks: int = 6             # tokens per window T (word chunk ids are clipped to [0, T))
    chunk_index_dim: int = 16
    chunk_seconds: float = 1.0    # duration of one token's chunk (20 frames at 20 fps)

    def __post_init__(self) -> None:
        if self.timing not in TIMINGS:
            raise ValueError(f"TranslatorConfig.timing must be one of {TIMINGS}, got {self.timing!r}")
        if self.first_token not in FIRST_TOKEN_MODES:
            raise ValueError(f"TranslatorConfig.first_token must be one of {FIRST_TOKEN_MODES}, "
                             f"got {self.first_token!r}")
        for name in ("vocab_size", "embed_dim", "hidden", "encoder_layers", "n_tokens",
                     "token_embed", "decoder_layers", "n_chunks", "chunk_index_dim", "time_bumps"):
            if getattr(self, name) < 1:
                raise ValueError(f"TranslatorConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.vocab_size < 2:
            raise ValueError(f"TranslatorConfig.vocab_size must cover PAD and UNK, got {self.vocab_size}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"TranslatorConfig.dropout must be in [0, 1), got {self.dropout}")
        if self.first_token == "given" and self.n_chunks < 2:
            raise ValueError('TranslatorConfig: first_token="given" needs n_chunks >= 2 (token 0 is '
                             'an input, so a window must have a token left to predict)')
        if self.chunk_seconds <= 0:
            raise ValueError(f"TranslatorConfig.chunk_seconds must be > 0, got {self.chunk_seconds}")


@dataclass
class EncodedWords:
    """The encoder's output for one batch, reused by every decoder step."""
    values: torch.Tensor   # (B, L, 2H) per-word states
    keys: torch.Tensor     # (B, L, A) W_e values + bias, precomputed for attention
    mask: torch.Tensor     # (B, L) True at real words
    summary: torch.Tensor  # (B, 2H) top-layer final states [forward; backward]
    times: torch.Tensor | None = None  # (B, L, 2) word onset and end, in chunks from the window start


@dataclass
class GenerationContext:
    """What one window's generation hands to the next: its last token, (B,) int64."""
    last_token: torch.Tensor


class WordEncoder(nn.Module):
    """Word ids (and optional chunk ids) -> per-word states and a summary; shared with BT."""

    def __init__(self, vocab_size: int, embed_dim: int, hidden: int, layers: int, dropout: float,
                 freeze_embeddings: bool = False, n_chunks: int = 0, chunk_dim: int = 0, extra_dim: int = 0):
        super().__init__()
        self.embedding = nn.Embedding(vocab_size, embed_dim, padding_idx=PAD)
        self.embedding.weight.requires_grad_(not freeze_embeddings)
        self.chunk_embedding = nn.Embedding(n_chunks, chunk_dim) if n_chunks > 0 else None
        self.extra_dim = extra_dim
        in_dim = embed_dim + (chunk_dim if n_chunks > 0 else 0) + extra_dim
        self.gru = nn.GRU(in_dim, hidden, layers, batch_first=True, bidirectional=True,
                          dropout=dropout if layers > 1 else 0.0)
        self.out_dim = 2 * hidden

    @torch.no_grad()
    def load_vectors(self, vectors: np.ndarray | torch.Tensor) -> None:
        """Copy pre-trained vectors (V, D) into the embedding; the PAD row is kept at zero."""
        v = torch.as_tensor(np.asarray(vectors, dtype=np.float32))
        if tuple(v.shape) != tuple(self.embedding.weight.shape):
            raise ValueError(f"word vectors have shape {tuple(v.shape)}, the embedding "
                             f"expects {tuple(self.embedding.weight.shape)}")
        if not torch.isfinite(v).all():
            raise ValueError("word vectors contain non-finite values")
        self.embedding.weight.copy_(v)
        self.embedding.weight[PAD].zero_()

    def forward(self, words: torch.Tensor, lengths: torch.Tensor, chunks: torch.Tensor | None = None,
                extra: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """words (B, L) int64, lengths (B,) -> values (B, L', 2H), mask (B, L'), summary (B, 2H).

        A window without words is encoded as a single PAD word (L' = max(L, 1)), so attention
        always has one position to attend to.
        """
        if words.shape[1] == 0:
            words = words.new_full((words.shape[0], 1), PAD)
            if chunks is not None:
                chunks = chunks.new_zeros((chunks.shape[0], 1))
            if extra is not None:
                extra = extra.new_zeros((extra.shape[0], 1, extra.shape[2]))
        B, L = words.shape
        lengths = lengths.to(torch.int64).clamp(min=1, max=L)
        mask = torch.arange(L, device=words.device)[None, :] < lengths.to(words.device)[:, None]
        x = self.embedding(words)  # (B, L, D)
        if self.chunk_embedding is not None:
            if chunks is None:
                raise ValueError("this encoder uses word chunk ids: pass word_chunks")
            x = torch.cat([x, self.chunk_embedding(chunks)], dim=-1)  # (B, L, D + C)
        if self.extra_dim:
            if extra is None:
                raise ValueError("this encoder uses per-word timing features: pass word times")
            x = torch.cat([x, extra], dim=-1)  # (B, L, D + E)
        # Packing keeps padding out of both GRU directions (the backward pass starts at the
        # last real word, not at the padding).
        packed = nn.utils.rnn.pack_padded_sequence(x, lengths.cpu(), batch_first=True,
                                                   enforce_sorted=False)
        out, h = self.gru(packed)  # h: (layers * 2, B, H), layer-major, forward first
        values, _ = nn.utils.rnn.pad_packed_sequence(out, batch_first=True, total_length=L)
        summary = torch.cat([h[-2], h[-1]], dim=-1)  # (B, 2H)
        return values, mask, summary


class RelativeTime(nn.Module):
    """Where each word lies relative to the chunk being decoded, as smooth features.

    r = (word onset - chunk start) in chunks. Gaussian bumps at centres from -3 to +2 chunks say how
    far back a word began (a gesture a word started up to three chunks ago may still be running,
    and it matters for the token how far into it this chunk is) or how soon it comes; a last
    feature flags the words that overlap the chunk. Bumps rather than r itself let attention and
    the output layer treat each offset on its own while neighbouring offsets share what they learn.
    """
    LO, HI = -3.0, 2.0

    def __init__(self, n: int):
        super().__init__()
        self.register_buffer("centres", torch.linspace(self.LO, self.HI, n))
        self.width = (self.HI - self.LO) / max(n - 1, 1)
        self.dim = n + 1

    def forward(self, times: torch.Tensor, t: int) -> torch.Tensor:
        # times (B, L, 2) -> (B, L, n + 1) for the chunk [t, t + 1)
        r = times[..., 0] - t
        bumps = torch.exp(-0.5 * ((r[..., None] - self.centres) / self.width) ** 2)
        inside = ((times[..., 0] < t + 1) & (times[..., 1] > t)).to(bumps.dtype)
        return torch.cat([bumps, inside[..., None]], dim=-1)


class AdditiveAttention(nn.Module):
    """Bahdanau attention: score_j = v^T tanh(W_h q + W_e e_j), softmax over unmasked j."""

    def __init__(self, query_dim: int, value_dim: int, attn_dim: int):
        super().__init__()
        self.query = nn.Linear(query_dim, attn_dim, bias=False)
        self.key = nn.Linear(value_dim, attn_dim)
        self.v = nn.Linear(attn_dim, 1, bias=False)

    def keys(self, values: torch.Tensor) -> torch.Tensor:
        return self.key(values)  # (B, L, A)

    def forward(self, query: torch.Tensor, keys: torch.Tensor, values: torch.Tensor,
                mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """query (B, Q), keys (B, L, A), values (B, L, E), mask (B, L) -> context (B, E), weights (B, L).

        keys may carry a per-step term already (relative timing), so they are (B, L, A) for this step."""
        scores = self.v(torch.tanh(self.query(query)[:, None, :] + keys)).squeeze(-1)  # (B, L)
        weights = F.softmax(scores.masked_fill(~mask, float("-inf")), dim=-1)
        context = torch.bmm(weights[:, None, :], values).squeeze(1)  # (B, E)
        return context, weights


def choose_tokens(logits: torch.Tensor, strategy: str, temperature: float = 1.0, top_k: int = 0,
                  generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, K) logits -> (B,) tokens: argmax, or a sample from softmax(logits / temperature)
    restricted to the top_k most likely tokens (top_k = 0: all)."""
    if strategy == "greedy":
        return logits.argmax(dim=-1)
    if strategy != "sample":
        raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
    if temperature <= 0:
        raise ValueError(f"temperature must be > 0, got {temperature}")
    z = logits.float() / temperature
    if top_k > 0:
        kth = torch.topk(z, min(top_k, z.shape[-1]), dim=-1).values[:, -1:]  # (B, 1)
        z = z.masked_fill(z < kth, float("-inf"))
    probs = F.softmax(z, dim=-1)
    where = generator.device if generator is not None else probs.device
    return torch.multinomial(probs.to(where), 1, generator=generator).squeeze(1).to(logits.device)


class Translator(nn.Module):
    def __init__(self, config: TranslatorConfig):
        super().__init__()
        self.config = config
        c = config
        relative = c.timing == "relative"
        # Relative timing also tells the encoder each word's place in the window and its length.
        self.encoder = WordEncoder(c.vocab_size, c.embed_dim, c.hidden, c.encoder_layers, c.dropout,
                                   c.freeze_embeddings,
                                   n_chunks=c.n_chunks if c.timing == "chunk" else 0,
                                   chunk_dim=c.chunk_index_dim, extra_dim=2 if relative else 0)
        enc_dim = self.encoder.out_dim
        self.relative = RelativeTime(c.time_bumps) if relative else None
        rel_dim = self.relative.dim if relative else 0
        self.relative_key = nn.Linear(rel_dim, c.hidden, bias=False) if relative else None
        ctx_dim = enc_dim + rel_dim  # the context carries the attended words' offsets too
        self.bridge = nn.Linear(enc_dim, c.decoder_layers * c.hidden)
        self.token_embedding = nn.Embedding(c.n_tokens + 1, c.token_embed)  # + START
        self.token_dropout = nn.Dropout(c.dropout)
        self.attention = AdditiveAttention(c.hidden, enc_dim, c.hidden)
        self.gru = nn.GRU(c.token_embed + ctx_dim, c.hidden, c.decoder_layers, batch_first=True,
                          dropout=c.dropout if c.decoder_layers > 1 else 0.0)
        self.head = nn.Linear(c.hidden + ctx_dim, c.n_tokens)

    @property
    def start_token(self) -> int:
        return self.config.n_tokens

    @property
    def first_scored_step(self) -> int:
        """The first position of `tokens` that the model predicts (1 in "given" mode, else 0)."""
        return 1 if self.config.first_token == "given" else 0

    def load_word_vectors(self, vectors: np.ndarray | torch.Tensor) -> None:
        self.encoder.load_vectors(vectors)

    def encode(self, words: torch.Tensor, lengths: torch.Tensor,
               times: torch.Tensor | None = None) -> EncodedWords:
        """times (B, L, 2): each word's onset and end in chunks from the window start (needed unless
        config.timing is "none")."""
        c = self.config
        if c.timing != "none" and times is None:
            raise ValueError(f'timing="{c.timing}" needs the word times: pass times (B, L, 2)')
        if times is not None and times.shape[1] == 0:
            times = times.new_zeros((times.shape[0], 1, 2))
        chunks = extra = None
        if c.timing == "chunk":
            chunks = times[..., 0].floor().clamp(0, c.n_chunks - 1).to(torch.int64)
        elif c.timing == "relative":
            extra = torch.stack([times[..., 0] / c.n_chunks, times[..., 1] - times[..., 0]], dim=-1)
        values, mask, summary = self.encoder(words, lengths, chunks, extra)
        return EncodedWords(values, self.attention.keys(values), mask, summary,
                            times if self.relative is not None else None)

    def initial_hidden(self, enc: EncodedWords) -> torch.Tensor:
        c = self.config
        h = torch.tanh(self.bridge(enc.summary))  # (B, layers * H)
        return h.view(-1, c.decoder_layers, c.hidden).transpose(0, 1).contiguous()  # (layers, B, H)

    def step(self, prev: torch.Tensor, hidden: torch.Tensor, enc: EncodedWords,
             t: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Decoder step for chunk t: prev (B,) token ids, hidden (layers, B, H) -> logits (B, K), hidden."""
        keys, values = enc.keys, enc.values
        if self.relative is not None:
            rel = self.relative(enc.times, t)                                   # (B, L, R)
            keys = keys + self.relative_key(rel)
            values = torch.cat([values, rel], dim=-1)                            # (B, L, 2H + R)
        context, _ = self.attention(hidden[-1], keys, values, enc.mask)         # (B, 2H [+ R])
        x = torch.cat([self.token_dropout(self.token_embedding(prev)), context], dim=-1)
        out, hidden = self.gru(x[:, None, :], hidden)  # out (B, 1, H)
        logits = self.head(torch.cat([out[:, 0], context], dim=-1))  # (B, K)
        return logits, hidden

    def forward(self, words: torch.Tensor, lengths: torch.Tensor, tokens: torch.Tensor,
                teacher_forcing_ratio: float = 1.0, generator: torch.Generator | None = None,
                times: torch.Tensor | None = None) -> torch.Tensor:
        """words (B, L), lengths (B,), tokens (B, T), times (B, L, 2) -> logits (B, T, K) (see the
        module docstring for which positions are predictions)."""
        B, T = tokens.shape
        enc = self.encode(words, lengths, times)
        hidden = self.initial_hidden(enc)
        steps: list[torch.Tensor] = []
        if self.config.first_token == "given":
            placeholder = torch.full((B, self.config.n_tokens), PLACEHOLDER_LOGIT,
                                     device=tokens.device)
            steps.append(placeholder.scatter(1, tokens[:, :1], 0.0))
            prev = tokens[:, 0]
        else:
            prev = torch.full((B,), self.start_token, dtype=torch.int64, device=tokens.device)
        for t in range(self.first_scored_step, T):
            logits, hidden = self.step(prev, hidden, enc, t)
            steps.append(logits)
            if t + 1 < T:
                prev = self._next_input(tokens[:, t], logits, teacher_forcing_ratio, generator)
        return torch.stack(steps, dim=1)  # (B, T, K)

    @staticmethod
    def _next_input(truth: torch.Tensor, logits: torch.Tensor, ratio: float,
                    generator: torch.Generator | None) -> torch.Tensor:
        if ratio >= 1.0:
            return truth
        predicted = logits.detach().argmax(dim=-1)
        if ratio <= 0.0:
            return predicted
        where = generator.device if generator is not None else truth.device
        forced = (torch.rand(truth.shape[0], generator=generator, device=where) < ratio)
        return torch.where(forced.to(truth.device), truth, predicted)

    def sequence_loss(self, logits: torch.Tensor, tokens: torch.Tensor,
                      targets: torch.Tensor | None = None) -> torch.Tensor:
        """Mean cross-entropy over the scored positions (all, or 1..T-1 in "given" mode).

        targets (K, K), optional: row y is the distribution to match when the true token is y (tokens whose
        motion is like y's share its weight); without it, the one-hot of y."""
        s = self.first_scored_step
        flat = logits[:, s:].reshape(-1, logits.shape[-1])
        truth = tokens[:, s:].reshape(-1)
        if targets is None:
            return F.cross_entropy(flat, truth)
        return -(targets[truth] * F.log_softmax(flat, dim=-1)).sum(-1).mean()

    @torch.no_grad()
    def generate(self, words: torch.Tensor, lengths: torch.Tensor, T: int,
                 first_token: torch.Tensor | None = None, strategy: str = "greedy",
                 temperature: float = 1.0, top_k: int = 0, generator: torch.Generator | None = None,
                 context: GenerationContext | None = None, times: torch.Tensor | None = None,
                 return_context: bool = False
                 ) -> torch.Tensor | tuple[torch.Tensor, GenerationContext]:
        """Tokens (B, T) for each window of words, in eval mode (dropout off).

        first_token (B,): token 0 in "given" mode (required there unless `context` is given);
            in "predict" mode, if passed, it replaces the predicted token 0.
        context: the previous window's GenerationContext; its last token becomes token 0
            (it takes precedence over first_token).
        return_context: also return the context for the next window.
        """
        if T < 1:
            raise ValueError(f"T must be >= 1, got {T}")
        if strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}, got {strategy!r}")
        B = words.shape[0]
        forced = context.last_token if context is not None else first_token
        if self.config.first_token == "given" and forced is None:
            raise ValueError('first_token="given": pass first_token (B,) or a context')
        if forced is not None:
            forced = torch.as_tensor(forced, dtype=torch.int64, device=words.device).reshape(-1)
            if forced.shape[0] != B:
                raise ValueError(f"first token has {forced.shape[0]} entries for {B} windows")
            if (forced < 0).any() or (forced >= self.config.n_tokens).any():
                raise ValueError(f"first tokens must lie in [0, {self.config.n_tokens})")

        was_training = self.training
        self.eval()
        try:
            enc = self.encode(words, lengths, times)
            hidden = self.initial_hidden(enc)
            out = torch.empty((B, T), dtype=torch.int64, device=words.device)
            if self.config.first_token == "predict":
                start = torch.full((B,), self.start_token, dtype=torch.int64, device=words.device)
                logits, hidden = self.step(start, hidden, enc, 0)
                out[:, 0] = (forced if forced is not None
                             else choose_tokens(logits, strategy, temperature, top_k, generator))
            else:
                out[:, 0] = forced
            for t in range(1, T):
                logits, hidden = self.step(out[:, t - 1], hidden, enc, t)
                out[:, t] = choose_tokens(logits, strategy, temperature, top_k, generator)
        finally:
            self.train(was_training)
        if return_context:
            return out, GenerationContext(last_token=out[:, -1].clone())
        return out
