"""The bodies of `g2v serve`'s requests and answers. FastAPI checks requests against these and /docs shows them.

Requests forbid unknown fields: a misspelt "temprature" would otherwise be dropped silently and the client
would get motion made with settings it did not ask for. They are strict about types for the same reason: a
seed of true or "3", or a temperature of "0.5", is a client's bug to report, not to guess at.
"""
from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

SEED_MAX = 2**32 - 1   # numpy's and torch's generators both take any seed in [0, 2^32)
TEMPERATURE_MIN, TEMPERATURE_MAX = 0.01, 100.0


class TimedWord(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    word: str = Field(description="the word as spoken; normalised as transcripts are (case, punctuation)")
    start: float = Field(allow_inf_nan=False, description="seconds from the start of the utterance")
    end: float = Field(allow_inf_nan=False, description="seconds from the start of the utterance, >= start")


class GenerateRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, json_schema_extra={"examples": [
        {"text": "show me the way over there"},
        {"words": [{"word": "show", "start": 0.0, "end": 0.35}, {"word": "me", "start": 0.4, "end": 0.55},
                   {"word": "everything", "start": 0.6, "end": 1.2}], "strategy": "sample",
         "temperature": 0.8, "seed": 7},
    ]})

    text: str | None = Field(None, description="what the agent says; words are spaced at the run's "
                                               "generate.speaking_rate (give either text or words)")
    words: list[TimedWord] | None = Field(None, description="the words with their times, e.g. from the TTS "
                                                             "engine; start times must not decrease")
    strategy: Literal["greedy", "sample"] | None = Field(None, description="token choice (default: the run's)")
    # The range params_schema gives generate.temperature: far below 0.01 the logits / temperature overflow
    # float32 and sampling fails; sampling that cold is greedy choice anyway.
    temperature: float | None = Field(None, ge=TEMPERATURE_MIN, le=TEMPERATURE_MAX, allow_inf_nan=False,
                                      description="sampling temperature (default: the run's)")
    seed: int | None = Field(None, ge=0, le=SEED_MAX, description="random seed (default: the run's)")


class Token(BaseModel):
    token: int = Field(description="gesture token (VQ-VAE code)")
    start: float = Field(description="seconds: the first frame it covers")
    end: float = Field(description="seconds: just past the last frame it covers")


class Motion(BaseModel):
    fps: float
    frames: int
    seconds: float
    joints: list[str] = Field(description="the skeleton joints that move, as named in GET /skeleton")
    canonical_joints: list[str] = Field(description="the model's name for each of those joints")
    rotations: list[list[list[float]]] = Field(
        description="[frame][joint] -> (w, x, y, z): the joint's rotation relative to its parent, in the "
                    "skeleton's axes (the rotation the BVH's channels encode); signs continuous over time")
    tokens: list[Token]
    words: list[TimedWord] = Field(description="the words the translator read (normalised), with their times")
    strategy: str
    temperature: float
    seed: int


class Skeleton(BaseModel):
    clip: str = Field(description="the corpus clip whose skeleton and root position the motion uses")
    joints: int
    channels: int
    rotated_joints: list[str]


class Defaults(BaseModel):
    strategy: str
    temperature: float
    seed: int
    speaking_rate: float


class Health(BaseModel):
    status: Literal["ok"]
    models: dict[str, str] = Field(description="stage -> artifact key of each model the service uses")
    fps: float
    frames_per_token: int
    max_seconds: float
    skeleton: Skeleton
    defaults: Defaults


class ErrorBody(BaseModel):
    error: str = Field(description="one line: what was wrong")
