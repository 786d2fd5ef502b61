"""The models of one pipeline run, loaded once, answering utterances: what `g2v serve` does, without HTTP.

An answer is made in two parts, so that concurrent requests can share the first:
- `tokens(jobs)`: the gesture tokens of one or more utterances, by the translator's decoding batched over them
  (g2v.serve.tokens.BatchDecoder, which gives each utterance `translate_clip`'s tokens);
- `rotations(u, params, tokens)` / `bvh(u, params, tokens)`: the rest of `Generator.motion` (decoding the tokens,
  projection, smoothing) and the answer's format, per utterance, with the same functions `g2v generate` calls.
So for the same words, settings and seed the service's motion is `g2v generate`'s, and its BVH is the same bytes
(tests/test_serve.py checks both against the command).

Nothing here writes into the store. A BVH is written by bvh.write_bvh, the one BVH writer, into a private
temporary directory, on tmpfs where there is one, and read back at once: a string-returning twin of write_bvh
would mean editing g2v/motion/bvh.py, whose source is part of every stage's key (ingest imports it), so every
artifact in every store would go stale for a refactor. For the same reason the serving code lives here and in
g2v/serve/tokens.py rather than in g2v/generation.py (the generate stage's code).

One MotionService is shared by the request threads: `Generator.decode` keeps no state between calls that matters
(its timings are overwritten), the root position is read once at start.
"""
from __future__ import annotations

import math
import os
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from g2v.errors import ParamError
from g2v.engine.lineage import resolve_models
from g2v.generation import Generator, reference_clip, timed_words, transcript_duration
from g2v.motion.bvh import write_bvh
from g2v.motion.canonical import rotations_from_features
from g2v.motion.quaternion import quaternions
from g2v.motion.rotations import project_to_so3
from g2v.motion.skeleton import CANONICAL_JOINTS
from g2v.motion.smooth import smooth_rotations
from g2v.serve.tokens import BatchDecoder, TokenJob
from g2v.systems import bvh_values, load_corpus_context
from g2v.text.transcripts import words_table

STRATEGIES = ("greedy", "sample")
DECODERS = ("vqvae", "retrieval")
# Six decimals keep a quaternion within 1e-6 of itself (far below what a rig shows) and the answer small.
DECIMALS = 6


class RequestError(ValueError):
    """A request the service will not answer: str() is the one line the client reads, `status` the HTTP code."""

    def __init__(self, message: str, status: int = 422):
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Utterance:
    words: list[str]        # normalised vocabulary pieces, as the translator reads them
    starts: list[float]     # seconds from the start of the utterance
    ends: list[float]
    duration: float         # seconds of motion to make


def _scratch_dir() -> str | None:
    """tmpfs when the machine has one (a BVH then never touches a disk), else the system's temporary dir."""
    shm = Path("/dev/shm")
    return str(shm) if shm.is_dir() and os.access(shm, os.W_OK) else None


class MotionService:
    def __init__(self, gen: Generator, corpus, models: dict[str, Path], defaults: dict, max_seconds: float):
        if defaults.get("decoder") not in DECODERS:
            raise ParamError(f"generate.decoder: expected one of {', '.join(DECODERS)}, "
                             f"got {defaults.get('decoder')!r}")
        if not (math.isfinite(max_seconds) and max_seconds > 0):
            raise ParamError(f"the longest utterance must be a positive number of seconds, got {max_seconds}")
        self.gen = gen
        self.corpus = corpus
        self.models = {stage: Path(path).name for stage, path in models.items()}
        self.defaults = dict(defaults)
        self.max_seconds = float(max_seconds)
        self.clip = reference_clip(corpus)
        self.info = corpus.clip(self.clip)
        source = self.info.joint_map.source
        # The BVH carries only the canonical joints the corpus skeleton has; the JSON answer carries the same.
        self._present = [i for i, s in enumerate(source) if s is not None]
        self.joints = [source[i] for i in self._present]
        self.canonical_joints = [CANONICAL_JOINTS[i] for i in self._present]
        self.decoder = BatchDecoder(gen.translator, gen.vocab,
                                    gen.first_token if gen.translator.config.first_token == "given" else None)
        self.root_position = corpus.mean_root_position(self.clip)
        self._tmp = tempfile.TemporaryDirectory(prefix="g2v-serve-", dir=_scratch_dir())
        self.hierarchy = self._warm_up()

    @classmethod
    def load(cls, store, key: str | None, defaults: dict, max_seconds: float) -> "MotionService":
        """The models behind translator (or generate) `key` in `store`, or the last run's when key is None."""
        dirs = resolve_models(store, key)
        corpus = load_corpus_context(dirs["ingest"], dirs["preprocess"])
        gen = Generator.load(dirs["preprocess"], dirs["dae"], dirs["vqvae"], dirs["chunk"], dirs["translator"],
                             corpus.fps, retrieval=defaults.get("decoder") == "retrieval")
        return cls(gen, corpus, dirs, defaults, max_seconds)

    def close(self) -> None:
        self._tmp.cleanup()

    # --- what a request asks for ------------------------------------------------------------------------------
    def from_text(self, text: str) -> Utterance:
        """Plain text, its words spaced at generate.speaking_rate (as `g2v generate --text`)."""
        words, starts, ends, duration = timed_words(text, self.defaults["speaking_rate"])
        if not words:
            raise RequestError("no words: the text has no letters or digits")
        return self._bounded(Utterance(words, starts, ends, duration))

    def from_words(self, items: Sequence[tuple[str, float, float]]) -> Utterance:
        """(word, start, end) triples in seconds, as a TTS engine times them (as `g2v generate --transcript`)."""
        if not items:
            raise RequestError("no words: 'words' is empty")
        previous = 0.0
        for i, (_, start, end) in enumerate(items):
            if not (math.isfinite(start) and math.isfinite(end)):
                raise RequestError(f"words[{i}]: times must be finite numbers of seconds")
            if start < 0:
                raise RequestError(f"words[{i}]: start {start:g} is negative; times are seconds from the "
                                   "start of the utterance")
            if end < start:
                raise RequestError(f"words[{i}]: end {end:g} is before its start {start:g}")
            if start < previous:
                raise RequestError(f"words[{i}]: start {start:g} is before the previous word's start "
                                   f"{previous:g}; word times must increase")
            previous = start
        duration = transcript_duration([end for _, _, end in items])
        if duration > self.max_seconds:  # before normalising a long list for nothing
            raise self._too_long(duration)
        table = words_table("request", pd.DataFrame({"word": [str(w) for w, _, _ in items],
                                                     "start": [float(s) for _, s, _ in items],
                                                     "end": [float(e) for _, _, e in items]}))
        if not len(table):
            raise RequestError("no words: none of the words has a letter or digit")
        return Utterance(table["norm"].tolist(), table["start"].tolist(), table["end"].tolist(), duration)

    def settings(self, strategy: str | None = None, temperature: float | None = None,
                 seed: int | None = None) -> dict:
        """The generate section with a request's choices over the run's defaults (None: the default)."""
        params = dict(self.defaults)
        if strategy is not None:
            if strategy not in STRATEGIES:
                raise RequestError(f"strategy: expected one of {', '.join(STRATEGIES)}, got {strategy!r}")
            params["strategy"] = strategy
        if temperature is not None:
            if not (math.isfinite(temperature) and temperature > 0):
                raise RequestError(f"temperature: expected a positive number, got {temperature!r}")
            params["temperature"] = float(temperature)
        if seed is not None:
            if seed < 0:
                raise RequestError(f"seed: expected an integer >= 0, got {seed}")
            params["seed"] = int(seed)
        return params

    def _bounded(self, u: Utterance) -> Utterance:
        if u.duration > self.max_seconds:
            raise self._too_long(u.duration)
        return u

    def _too_long(self, duration: float) -> RequestError:
        return RequestError(f"the utterance lasts {duration:.1f} s; this service answers at most "
                            f"{self.max_seconds:g} s (g2v serve --max-seconds)")

    # --- answers ----------------------------------------------------------------------------------------------
    def frames(self, u: Utterance) -> int:
        """Frames of motion for the utterance (as g2v.generation.utterance_motion counts them)."""
        return max(1, int(round(u.duration * self.gen.fps)))

    def job(self, u: Utterance, params: dict) -> TokenJob:
        """What the translator is asked for this utterance (Generator.motion's call of Generator.tokens)."""
        return TokenJob(u.words, u.starts, u.ends, -(-self.frames(u) // self.gen.chunk_len),
                        strategy=params["strategy"], temperature=params["temperature"], top_k=params["top_k"],
                        seed=params["seed"])

    def tokens(self, jobs: list[TokenJob]) -> list[list[int]]:
        """The tokens of several utterances at once (one batched decoding pass); each is translate_clip's."""
        return self.decoder.tokens(jobs)

    def motion(self, u: Utterance, params: dict, tokens: list[int] | None = None) -> tuple[list[int], np.ndarray]:
        """Tokens and smoothed rotations (n_frames, 15, 3, 3): Generator.motion, from given tokens (else
        decoded here alone)."""
        if tokens is None:
            tokens = self.tokens([self.job(u, params)])[0]
        gen = self.gen
        x = gen.decode(tokens, self.frames(u), seed=params["seed"])
        R = project_to_so3(rotations_from_features(x))
        R = smooth_rotations(R, gen.chunk_len, params["boundary_frames"], params["savgol_window"],
                             params["savgol_order"])
        return tokens, R

    def bvh(self, u: Utterance, params: dict, tokens: list[int] | None = None) -> bytes:
        """The BVH `g2v generate` would write for this utterance (g2v.generation.utterance_to_bvh): the corpus
        skeleton of self.clip, its mean root position."""
        _, R = self.motion(u, params, tokens)
        path = Path(self._tmp.name) / f"{uuid.uuid4().hex}.bvh"
        try:
            write_bvh(path, self.info.skeleton, 1.0 / self.gen.fps, bvh_values(self.info, R, self.root_position))
            return path.read_bytes()
        finally:
            path.unlink(missing_ok=True)

    def rotations(self, u: Utterance, params: dict, tokens: list[int] | None = None) -> dict:
        """The same motion as data: per frame, each skeleton joint's local rotation as a quaternion (w, x, y, z),
        and the gesture tokens with the seconds each one covers."""
        tokens, R = self.motion(u, params, tokens)
        q = np.round(quaternions(R[:, self._present]), DECIMALS)
        fps, n, frames = self.gen.fps, self.gen.chunk_len, len(R)
        return {
            "fps": fps, "frames": frames, "seconds": frames / fps,
            "joints": self.joints, "canonical_joints": self.canonical_joints,
            "rotations": q.tolist(),
            "tokens": [{"token": int(t), "start": i * n / fps, "end": min((i + 1) * n, frames) / fps}
                       for i, t in enumerate(tokens)],
            "words": [{"word": w, "start": s, "end": e} for w, s, e in zip(u.words, u.starts, u.ends)],
            "strategy": params["strategy"], "temperature": params["temperature"], "seed": params["seed"],
        }

    def health(self) -> dict:
        sk = self.info.skeleton
        return {
            "status": "ok",
            "models": self.models,
            "fps": self.gen.fps,
            "frames_per_token": self.gen.chunk_len,
            "max_seconds": self.max_seconds,
            "skeleton": {"clip": self.clip, "joints": len(sk.joints), "channels": sk.n_channels,
                         "rotated_joints": self.joints},
            "defaults": {k: self.defaults[k] for k in ("strategy", "temperature", "seed", "speaking_rate")},
        }

    def _warm_up(self) -> str:
        """One short utterance down both paths: the first torch call of a process is slow. Returns the BVH's
        HIERARCHY section, which GET /skeleton answers."""
        u = self.from_text("hello")
        self.rotations(u, self.defaults)
        text = self.bvh(u, self.defaults).decode("utf-8")
        return text[:text.index("MOTION\n")]
