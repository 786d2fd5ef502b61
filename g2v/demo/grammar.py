"""A corpus spec's sentence grammar: clause templates over small word lists, some around a trigger word.

A `Lexicon` holds word lists by category and clause templates. A template is a string of words where
``<category>`` picks a word of that category and ``_`` is the trigger word's place (trigger templates
only), e.g. "put <pronoun> _". Sentences come out as tuples of `Token`s in spoken order, with the surface
form the spec's transcripts use: ASR style (mostly lower case, "I" capitalised, a trailing "." or ","
now and then, like the Trinity transcripts), or plain lower-case words without marks (the Talking With
Hands TSV files). Each trigger word is used ONLY in its trigger role and no other word normalises to it,
so every occurrence of a trigger word in a transcript is a planted event (`Lexicon.check`).

A sentence is one or two clauses ("..., and ..."). A trigger clause is built around one trigger word; a
plain clause has none. The caller says which trigger (if any) each clause carries, so that it can
balance trigger counts across a corpus; see `g2v.demo.timeline`.
"""
from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from g2v.text.normalise import normalise_word

_SLOT = "_"
_CATEGORY = re.compile(r"^<([a-z_0-9]+)>$")


@dataclass(frozen=True)
class Token:
    """One spoken word: its transcript spelling and, for a trigger word, the normalised trigger."""

    text: str
    trigger: str | None = None


@dataclass(frozen=True)
class Lexicon:
    """Trigger words (word -> gesture name), filler word lists and clause templates of one spec."""

    triggers: Mapping[str, str]
    words: Mapping[str, tuple[str, ...]]
    plain: tuple[str, ...]
    trigger_clauses: Mapping[str, tuple[str, ...]]
    comma_after: frozenset[str] = frozenset()   # triggers that take a comma when more words follow ("yes,")
    asr_style: bool = True                      # capitals and sentence marks as ASR writes them

    def check(self) -> None:
        """Raise ValueError unless every trigger has templates and no filler word normalises to a trigger."""
        if set(self.trigger_clauses) != set(self.triggers):
            raise ValueError(f"trigger templates {sorted(self.trigger_clauses)} do not match the triggers "
                             f"{sorted(self.triggers)}")
        fillers = {w for ws in self.words.values() for w in ws}
        for template in self.plain + tuple(t for ts in self.trigger_clauses.values() for t in ts):
            for piece in template.split():
                m = _CATEGORY.match(piece)
                if m and m.group(1) not in self.words:
                    raise ValueError(f"template {template!r} names an unknown category {piece}")
                if not m and piece != _SLOT:
                    fillers.add(piece)
        for trigger, templates in self.trigger_clauses.items():
            if not templates or not all(t.split().count(_SLOT) == 1 for t in templates):
                raise ValueError(f"every template of trigger {trigger!r} must hold one '{_SLOT}'")
        clash = sorted(w for w in fillers if set(normalise_word(w).split()) & set(self.triggers))
        if clash:
            raise ValueError(f"filler words {clash} normalise to trigger words: they would be planted events")


def _pick(rng: np.random.Generator, words: tuple[str, ...]) -> str:
    return words[int(rng.integers(len(words)))]


def _fill(rng: np.random.Generator, lexicon: Lexicon, template: str, trigger: str | None) -> list[str]:
    out = []
    for piece in template.split():
        m = _CATEGORY.match(piece)
        if m:
            out.append(_pick(rng, lexicon.words[m.group(1)]))
        elif piece == _SLOT:
            out.append(_SLOT)
        else:
            out.append(piece)
    return out


def _clause(rng: np.random.Generator, lexicon: Lexicon, trigger: str | None) -> list[str]:
    if trigger is None:
        return _fill(rng, lexicon, _pick(rng, lexicon.plain), None)
    if trigger not in lexicon.triggers:
        raise ValueError(f"unknown trigger word {trigger!r}; expected one of {sorted(lexicon.triggers)}")
    return _fill(rng, lexicon, _pick(rng, lexicon.trigger_clauses[trigger]), trigger)


def sentence(rng: np.random.Generator, lexicon: Lexicon, triggers: tuple[str | None, ...]) -> tuple[Token, ...]:
    """One sentence with one clause per entry of `triggers` (None = a plain clause), joined by "and".

    In ASR style, as Google Speech-to-Text writes: the first word is capitalised about a third of the
    time, "I" always (it is so in the word lists); the sentence ends in "." about half the time and "?"
    rarely; clauses are joined by ", and"; a `comma_after` trigger before more words takes a comma.
    Punctuation is part of the word's text. Without ASR style the words stay as the lexicon has them.
    """
    if not 1 <= len(triggers) <= 2:
        raise ValueError(f"a sentence has one or two clauses, got {len(triggers)}")
    words: list[str] = []
    trigger_at: dict[int, str] = {}
    for c, trigger in enumerate(triggers):
        clause = _clause(rng, lexicon, trigger)
        if c > 0:
            if lexicon.asr_style:
                words[-1] += ","
            words.append("and")
        for w in clause:
            if w == _SLOT:
                trigger_at[len(words)] = trigger  # type: ignore[assignment]
                words.append(trigger)  # type: ignore[arg-type]
            else:
                words.append(w)
    # Drawn whatever the style, so that both styles consume the same random numbers.
    capitalise, end = rng.random() < 0.35, rng.random()
    if lexicon.asr_style:
        for i, trigger in trigger_at.items():
            if trigger in lexicon.comma_after and i + 1 < len(words) and not words[i].endswith(","):
                words[i] += ","
        if capitalise:
            words[0] = words[0][0].upper() + words[0][1:]
        if end < 0.05:
            words[-1] = words[-1].rstrip(",") + "?"
        elif end < 0.55:
            words[-1] = words[-1].rstrip(",") + "."
    return tuple(Token(w, trigger_at.get(i)) for i, w in enumerate(words))
