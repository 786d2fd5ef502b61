"""The demo corpus's sentence grammar: a few templates over small word lists, some with a trigger word.

Sentences come out as tuples of `Token`s in spoken order, with the surface form an ASR system would
write (mostly lower case, "I" capitalised, a trailing "." or "," now and then, like the Trinity
transcripts) and, for trigger words, the trigger they stand for. Each trigger word is used ONLY in its
trigger role and no other word normalises to it, so every occurrence of a trigger word in a transcript
is a planted event.

A sentence is one or two clauses ("..., and ..."). A trigger clause is built around one trigger word;
a plain clause has none. The caller says which trigger (if any) each clause carries, so that it can
balance trigger counts across a corpus; see `g2v.demo.timeline`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# The six trigger words and the planted gesture each one starts (names defined in g2v.demo.gestures).
TRIGGERS: dict[str, str] = {
    "there": "point",
    "everything": "sweep",
    "yes": "nod",
    "maybe": "shrug",
    "myself": "chest",
    "up": "raise",
}

SUBJECTS = ("I", "we", "you", "they", "people")
VERBS = ("build", "see", "take", "make", "find", "show", "try", "learn", "use", "need", "want",
         "like", "give", "keep")
VERBS_3RD = ("works", "grows", "moves", "changes", "helps", "looks", "starts", "runs")
VERBS_PAST = ("made", "built", "found", "fixed", "tried", "learned", "wrote")
ADJECTIVES = ("small", "big", "new", "old", "simple", "strange", "good", "real", "different", "whole")
NOUNS = ("model", "data", "idea", "picture", "problem", "result", "system", "computer", "network",
         "story", "world", "question", "answer", "brain", "machine", "book")
ADVERBS = ("quickly", "today", "again", "slowly", "together", "now", "really", "well")
MODALS = ("can", "will", "should", "might", "could")
PRONOUNS = ("it", "them", "this", "that")


@dataclass(frozen=True)
class Token:
    """One spoken word: its transcript spelling and, for a trigger word, the normalised trigger."""

    text: str
    trigger: str | None = None


def _pick(rng: np.random.Generator, words: tuple[str, ...]) -> str:
    return words[int(rng.integers(len(words)))]


def _plain_clause(rng: np.random.Generator) -> list[str]:
    kind = int(rng.integers(7))
    if kind == 0:
        return [_pick(rng, SUBJECTS), _pick(rng, VERBS), "the", _pick(rng, ADJECTIVES), _pick(rng, NOUNS)]
    if kind == 1:
        return [_pick(rng, SUBJECTS), _pick(rng, MODALS), _pick(rng, VERBS), "a", _pick(rng, NOUNS),
                _pick(rng, ADVERBS)]
    if kind == 2:
        return ["the", _pick(rng, NOUNS), _pick(rng, VERBS_3RD), _pick(rng, ADVERBS)]
    if kind == 3:
        return [_pick(rng, SUBJECTS), _pick(rng, VERBS), _pick(rng, PRONOUNS), _pick(rng, ADVERBS)]
    if kind == 4:
        return ["it's", "a", _pick(rng, ADJECTIVES), _pick(rng, NOUNS)]
    if kind == 5:
        return ["I'm", "going", "to", _pick(rng, VERBS), "the", _pick(rng, NOUNS)]
    return ["so", _pick(rng, SUBJECTS), _pick(rng, VERBS_PAST), "the", _pick(rng, NOUNS)]


# Marks the trigger word's place in a clause built below.
_SLOT = "\0"


def _trigger_clause(rng: np.random.Generator, trigger: str) -> list[str]:
    """A short clause (1-4 words) around the trigger: short clauses keep the planted events dense."""
    if trigger == "there":
        options = [["over", _SLOT], ["look", _SLOT], ["put", _pick(rng, PRONOUNS), _SLOT],
                   [_pick(rng, SUBJECTS), _pick(rng, VERBS), "it", _SLOT]]
    elif trigger == "everything":
        options = [[_SLOT], [_pick(rng, SUBJECTS), _pick(rng, VERBS), _SLOT],
                   [_SLOT, _pick(rng, VERBS_3RD)], [_SLOT, "is", _pick(rng, ADJECTIVES)]]
    elif trigger == "yes":
        options = [[_SLOT], [_SLOT, _pick(rng, SUBJECTS), _pick(rng, VERBS), _pick(rng, PRONOUNS)]]
    elif trigger == "maybe":
        options = [[_SLOT], [_SLOT, _pick(rng, SUBJECTS), _pick(rng, MODALS)],
                   [_SLOT, _pick(rng, SUBJECTS), _pick(rng, VERBS), _pick(rng, PRONOUNS)]]
    elif trigger == "myself":
        options = [["I", _pick(rng, VERBS_PAST), "it", _SLOT], ["I", "did", "it", _SLOT]]
    elif trigger == "up":
        options = [["pick", "it", _SLOT], [_pick(rng, PRONOUNS), "goes", _SLOT], ["look", _SLOT]]
    else:
        raise ValueError(f"unknown trigger word {trigger!r}; expected one of {sorted(TRIGGERS)}")
    return options[int(rng.integers(len(options)))]


def sentence(rng: np.random.Generator, triggers: tuple[str | None, ...]) -> tuple[Token, ...]:
    """One sentence with one clause per entry of `triggers` (None = a plain clause), joined by ", and".

    Capitalisation and punctuation follow the ASR style: the first word is capitalised about a third of
    the time, "I" always; the sentence ends in "." about half the time and "?" rarely; "yes" before more
    words takes a comma. Punctuation is part of the word's text, as in Google Speech-to-Text output.
    """
    if not 1 <= len(triggers) <= 2:
        raise ValueError(f"a sentence has one or two clauses, got {len(triggers)}")
    words: list[str] = []
    trigger_at: dict[int, str] = {}
    for c, trigger in enumerate(triggers):
        clause = _plain_clause(rng) if trigger is None else _trigger_clause(rng, trigger)
        if c > 0:
            words[-1] += ","
            words.append("and")
        for w in clause:
            if w == _SLOT:
                trigger_at[len(words)] = trigger  # type: ignore[assignment]
                words.append(trigger)  # type: ignore[arg-type]
            else:
                words.append(w)
    for i, trigger in trigger_at.items():
        if trigger == "yes" and i + 1 < len(words) and not words[i].endswith(","):
            words[i] += ","
    if rng.random() < 0.35:
        words[0] = words[0][0].upper() + words[0][1:]
    end = rng.random()
    if end < 0.05:
        words[-1] = words[-1].rstrip(",") + "?"
    elif end < 0.55:
        words[-1] = words[-1].rstrip(",") + "."
    return tuple(Token(w, trigger_at.get(i)) for i, w in enumerate(words))

