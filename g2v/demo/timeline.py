"""When each word of a demo clip is spoken, where its planted gestures start, and when nothing is said.

Trigger words are spoken at natural times, to the millisecond: the planted gesture starts at the word's
onset wherever that falls, with no relation to the model's 20-frame chunks, so a gesture usually starts
inside a chunk and, being longer than one, spans two or three. The one constraint is that planted
gestures never overlap: a trigger word waits (its pause stretched) until at least `gesture_gap` seconds
(drawn per event, from 0.4 s) after the previous planted gesture's end.

Word timing follows the Trinity transcripts' statistics loosely: words last 0.2-0.5 s (longer words
longer), often touch their neighbour, pauses between sentences last 0.4-1.5 s (longer where a trigger
word opening the next sentence waits for the previous gesture to end). All times are rounded to
milliseconds, the resolution of the transcript files.

Trigger density: the default demo needs each of its six triggers >= 15 times in 5 minutes, one planted
event every ~3.3 s. An event and its gap take >= 1.6 s and a sentence with its pause about 2.5-3 s, so
most clauses carry a trigger (`Speech.trigger_clause_share`, 0.85). Trigger words are dealt from
shuffled decks of all triggers, so the counts stay balanced.

`place_spontaneous` picks the times of the base motion's spontaneous movements: random, tied to no
word, and never within `gap` seconds of a planted gesture.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from g2v.demo.grammar import Lexicon, Token, sentence


@dataclass(frozen=True)
class Speech:
    """How a spec's speaker talks: clause mix, pauses, word lengths, gaps between planted gestures."""

    trigger_clause_share: float = 0.85      # chance that a clause is built around a trigger word
    two_clause_share: float = 0.4           # chance that a sentence has two clauses
    sentence_pause: tuple[float, float] = (0.4, 1.5)   # silence between sentences (and before the first)
    word_seconds: tuple[float, float] = (0.2, 0.5)
    gesture_gap: tuple[float, float] = (0.4, 0.8)      # a planted gesture's end -> the next onset, s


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
class Movement:
    """A spontaneous movement of the base motion: `kind` over [start, end) s, tied to no word."""

    kind: str
    start: float
    end: float


@dataclass(frozen=True)
class ClipScript:
    """What is said in one clip (sentences of timed words) and the planted gestures it causes."""

    sentences: tuple[tuple[TimedWord, ...], ...]
    events: tuple[Event, ...]


class TriggerDeck:
    """Deals trigger words from shuffled decks of all of them, so counts never differ by more than one deck."""

    def __init__(self, rng: np.random.Generator, triggers: Mapping[str, str]):
        self._rng = rng
        self._words = sorted(triggers)
        self._cards: list[str] = []

    def deal(self) -> str:
        if not self._cards:
            self._cards = [self._words[i] for i in self._rng.permutation(len(self._words))]
        return self._cards.pop()

    def put_back(self, words: list[str]) -> None:
        """Return cards that were dealt but not used; they come out again first, in the same order."""
        self._cards.extend(reversed(words))


def _ms(t: float) -> float:
    return round(t, 3)


def _word_seconds(rng: np.random.Generator, text: str, speech: Speech) -> float:
    letters = sum(ch.isalpha() for ch in text)
    base = 0.12 + 0.045 * letters
    return float(np.clip(base * rng.uniform(0.85, 1.15), *speech.word_seconds))


def _place_sentence(rng: np.random.Generator, tokens: tuple[Token, ...], prev_end: float, last_end: float,
                    lexicon: Lexicon, seconds: Mapping[str, float], speech: Speech,
                    limit: float) -> tuple[list[TimedWord], list[Event]] | None:
    """Lay the tokens out after the previous sentence's end; None when it would run past `limit` s.

    A trigger word comes at its natural time unless the previous planted gesture (ending at `last_end`)
    is too close; then its pause is stretched to the drawn gap.
    """
    words: list[TimedWord] = []
    events: list[Event] = []
    t = prev_end
    for i, token in enumerate(tokens):
        if i == 0:
            gap = rng.uniform(*speech.sentence_pause)
        elif tokens[i - 1].text.endswith(","):
            gap = rng.uniform(0.1, 0.25)
        else:
            gap = 0.0 if rng.random() < 0.5 else rng.uniform(0.02, 0.12)
        t += gap
        start = _ms(t)
        if token.trigger is not None:
            gesture = lexicon.triggers[token.trigger]
            start = _ms(max(t, last_end + rng.uniform(*speech.gesture_gap)))
            end = _ms(start + seconds[gesture])
            if end > limit:
                return None
            last_end = end
            events.append(Event(token.trigger, start, end, gesture))
        end = _ms(start + _word_seconds(rng, token.text, speech))
        if end > limit:
            return None
        words.append(TimedWord(token.text, start, end, token.trigger))
        t = end
    return words, events


def layout_clip(rng: np.random.Generator, deck: TriggerDeck, clip_seconds: float, lexicon: Lexicon,
                seconds: Mapping[str, float], speech: Speech) -> ClipScript:
    """Sentences one after another until the next would not fit in `clip_seconds`.

    `seconds` gives each planted gesture's duration (gesture name -> s).
    """
    sentences: list[tuple[TimedWord, ...]] = []
    events: list[Event] = []
    prev_end = 0.0
    last_end = -math.inf
    while True:
        n_clauses = 2 if rng.random() < speech.two_clause_share else 1
        triggers = tuple(deck.deal() if rng.random() < speech.trigger_clause_share else None
                         for _ in range(n_clauses))
        tokens = sentence(rng, lexicon, triggers)
        placed = _place_sentence(rng, tokens, prev_end, last_end, lexicon, seconds, speech, clip_seconds)
        if placed is None:
            deck.put_back([w for w in triggers if w is not None])
            break
        words, new_events = placed
        sentences.append(tuple(words))
        events.extend(new_events)
        if new_events:
            last_end = new_events[-1].end
        prev_end = words[-1].end
    return ClipScript(tuple(sentences), tuple(events))


def _free_starts(taken: list[tuple[float, float]], length: float, gap: float, lo: float,
                 hi: float) -> list[tuple[float, float]]:
    """Ranges of start times in [lo, hi - length] at which [start, start + length) keeps `gap` s from `taken`."""
    ranges, t = [], lo
    for a, b in sorted(taken) + [(hi + gap, hi + gap)]:
        last = min(a - gap, hi) - length
        if last > t:
            ranges.append((t, last))
        t = max(t, b + gap)
    return ranges


def place_spontaneous(rng: np.random.Generator, events: tuple[Event, ...], clip_seconds: float,
                      seconds: Mapping[str, float], per_minute: float, gap: float) -> tuple[Movement, ...]:
    """Spontaneous movements (kind -> duration in `seconds`) at random times, about `per_minute` a minute.

    A movement's start is drawn uniformly from the times at which it keeps `gap` s from every planted
    gesture and every movement placed before it (and stays 0.5 s inside the clip); when there is no such
    time it is left out. The same random draws are made either way, so one movement's fate never shifts
    the next.
    """
    if not seconds or per_minute <= 0:
        return ()
    kinds = sorted(seconds)
    taken = [(e.start, e.end) for e in events]
    out: list[Movement] = []
    for _ in range(int(rng.poisson(per_minute * clip_seconds / 60.0))):
        kind, u = kinds[int(rng.integers(len(kinds)))], rng.random()
        ranges = _free_starts(taken, seconds[kind], gap, 0.5, clip_seconds - 0.5)
        total = sum(b - a for a, b in ranges)
        if total <= 0:
            continue
        left = u * total
        for a, b in ranges:
            if left <= b - a:
                start = _ms(a + left)
                break
            left -= b - a
        end = _ms(start + seconds[kind])
        taken.append((start, end))
        out.append(Movement(kind, start, end))
    return tuple(sorted(out, key=lambda m: m.start))
