"""When each word of a demo clip is spoken, and where its planted gestures start.

Design choice (what makes the planted relation learnable and measurable with fixed chunking): every
trigger word's onset is put on a multiple of `gesture_seconds` of clip time, which at the default of
1.0 s is a whole second, by stretching the pause before it; consecutive planted gestures are kept at
least one gesture length apart (onsets >= 2 * gesture_seconds apart). With the model's 20 fps and
20-frame chunks starting at frame 0, chunk k covers [k, k + 1) s, so each planted gesture fills
exactly one chunk, no chunk holds two gestures, and the chunk after a gesture is idle again. A
translator that learns "this word -> this token" can then reproduce the gesture, and the detector in
`g2v.demo.relation` can look for it at a known place.

Word timing follows the Trinity transcripts' statistics loosely: words last 0.2-0.5 s (longer words
longer), often touch their neighbour, pauses between sentences last 0.4-1.5 s (up to 1.8 s where a
trigger word opening the next sentence waits for its onset). All times are rounded to milliseconds,
the resolution of the transcript files.

Trigger density: each of the six triggers must occur >= 15 times in the default 5-minute corpus, i.e.
one planted event every ~3 s. An event and its gap take >= 2 s and a sentence with its pause about
2.5-3 s, so most sentences must carry a trigger: with `TRIGGER_CLAUSE_SHARE` = 0.85 about 89 % do
(a third, as one might wish for, would give only ~5 events per trigger). Trigger words are dealt from
shuffled decks of all six, so the counts stay balanced: 15-19 per trigger for seeds 0-29.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from g2v.demo.grammar import TRIGGERS, Token, sentence

TRIGGER_CLAUSE_SHARE = 0.85     # chance that a clause is built around a trigger word
TWO_CLAUSE_SHARE = 0.4          # chance that a sentence has two clauses
SENTENCE_PAUSE_S = (0.4, 1.5)   # silence between sentences (and before the first)
WORD_SECONDS = (0.2, 0.5)


@dataclass(frozen=True)
class TimedWord:
    """A word of the transcript with its times in seconds; `trigger` is set for a trigger word."""

    text: str
    start: float
    end: float
    trigger: str | None = None


@dataclass(frozen=True)
class Event:
    """A planted gesture: `gesture` over [start, end) s, started by trigger `word` at its onset."""

    word: str
    start: float
    end: float
    gesture: str


@dataclass(frozen=True)
class ClipScript:
    """What is said in one clip (sentences of timed words) and the planted gestures it causes."""

    sentences: tuple[tuple[TimedWord, ...], ...]
    events: tuple[Event, ...]


class TriggerDeck:
    """Deals trigger words from shuffled decks of all six, so counts never differ by more than one deck."""

    def __init__(self, rng: np.random.Generator):
        self._rng = rng
        self._cards: list[str] = []

    def deal(self) -> str:
        if not self._cards:
            words = sorted(TRIGGERS)
            self._cards = [words[i] for i in self._rng.permutation(len(words))]
        return self._cards.pop()

    def put_back(self, words: list[str]) -> None:
        """Return cards that were dealt but not used; they come out again first, in the same order."""
        self._cards.extend(reversed(words))


def _ms(t: float) -> float:
    return round(t, 3)


def _word_seconds(rng: np.random.Generator, text: str) -> float:
    letters = sum(ch.isalpha() for ch in text)
    base = 0.12 + 0.045 * letters
    return float(np.clip(base * rng.uniform(0.85, 1.15), *WORD_SECONDS))


def _next_onset(t: float, last_onset: float, gesture_seconds: float) -> float:
    """The first multiple of gesture_seconds at or after t that keeps one gesture length of gap."""
    earliest = max(t, last_onset + 2.0 * gesture_seconds)
    k = math.ceil(earliest / gesture_seconds - 1e-9)
    return _ms(k * gesture_seconds)


def _place_sentence(rng: np.random.Generator, tokens: tuple[Token, ...], prev_end: float, last_onset: float,
                    gesture_seconds: float, limit: float) -> tuple[list[TimedWord], list[Event]] | None:
    """Lay the tokens out after the previous sentence's end; None when it would run past `limit` s.

    A sentence that opens with a trigger word starts at the first onset allowed after the shortest
    sentence pause (so its pause is 0.4 s plus less than one gesture length); any other sentence after a
    random pause. Inside a sentence a trigger word waits for its onset after the natural gap.
    """
    words: list[TimedWord] = []
    events: list[Event] = []
    t = prev_end
    for i, token in enumerate(tokens):
        if i == 0:
            gap = SENTENCE_PAUSE_S[0] if token.trigger is not None else rng.uniform(*SENTENCE_PAUSE_S)
        elif tokens[i - 1].text.endswith(","):
            gap = rng.uniform(0.1, 0.25)
        else:
            gap = 0.0 if rng.random() < 0.5 else rng.uniform(0.02, 0.12)
        t += gap
        start = _ms(t)
        if token.trigger is not None:
            start = _next_onset(t, last_onset, gesture_seconds)
            if start + gesture_seconds > limit:
                return None
            last_onset = start
            events.append(Event(token.trigger, start, _ms(start + gesture_seconds), TRIGGERS[token.trigger]))
        end = _ms(start + _word_seconds(rng, token.text))
        if end > limit:
            return None
        words.append(TimedWord(token.text, start, end, token.trigger))
        t = end
    return words, events


def layout_clip(rng: np.random.Generator, deck: TriggerDeck, clip_seconds: float,
                gesture_seconds: float) -> ClipScript:
    """Sentences one after another until the next would not fit in `clip_seconds`."""
    sentences: list[tuple[TimedWord, ...]] = []
    events: list[Event] = []
    prev_end = 0.0
    last_onset = -math.inf
    while True:
        n_clauses = 2 if rng.random() < TWO_CLAUSE_SHARE else 1
        triggers = tuple(deck.deal() if rng.random() < TRIGGER_CLAUSE_SHARE else None
                         for _ in range(n_clauses))
        tokens = sentence(rng, triggers)
        placed = _place_sentence(rng, tokens, prev_end, last_onset, gesture_seconds, clip_seconds)
        if placed is None:
            deck.put_back([w for w in triggers if w is not None])
            break
        words, new_events = placed
        sentences.append(tuple(words))
        events.extend(new_events)
        if new_events:
            last_onset = new_events[-1].start
        prev_end = words[-1].end
    return ClipScript(tuple(sentences), tuple(events))
