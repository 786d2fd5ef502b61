"""Word vocabulary for the text encoders: word <-> integer id, built from the training words.

Ids 0 and 1 are reserved: PAD (fills the tail of a padded batch; its embedding row stays zero)
and UNK (every word not in the vocabulary). The remaining words are ordered by descending count,
ties broken alphabetically, so the same training words always give the same ids whatever order
they were seen in.

Words are taken as given: normalisation (lower case, apostrophes removed, other punctuation to
spaces) belongs to the transcript readers, so the vocabulary never changes a word it is handed.

`to_dict` / `from_dict` give a JSON-able form a stage can write next to the model it belongs to.
"""
from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, Iterable, Sequence

from g2v.errors import InputError

PAD = 0
UNK = 1
SPECIALS = ("<pad>", "<unk>")
FORMAT = "g2v-vocab"
VERSION = 1


class Vocab:
    """An immutable word list; `words[i]` is the word with id i (specials first)."""

    def __init__(self, words: Sequence[str]):
        words = list(words)
        if tuple(words[:len(SPECIALS)]) != SPECIALS:
            raise ValueError(f"a vocabulary must start with the specials {SPECIALS}, got {words[:2]}")
        index: dict[str, int] = {}
        for i, w in enumerate(words):
            if not isinstance(w, str) or not w:
                raise ValueError(f"vocabulary entry {i} is not a non-empty string: {w!r}")
            if w in index:
                raise ValueError(f"vocabulary entry {i} repeats {w!r} (first at {index[w]})")
            index[w] = i
        self._words = tuple(words)
        self._index = index

    @classmethod
    def build(cls, sentences: Iterable[Iterable[str]], min_count: int = 1,
              max_size: int | None = None) -> "Vocab":
        """Vocabulary of the words seen at least min_count times (at most max_size, specials
        included, keeping the most frequent)."""
        if min_count < 1:
            raise ValueError(f"min_count must be >= 1, got {min_count}")
        if max_size is not None and max_size < len(SPECIALS):
            raise ValueError(f"max_size must be >= {len(SPECIALS)}, got {max_size}")
        counts: Counter[str] = Counter()
        for sentence in sentences:
            counts.update(w for w in sentence if w and w not in SPECIALS)
        kept = sorted((w for w, c in counts.items() if c >= min_count),
                      key=lambda w: (-counts[w], w))
        if max_size is not None:
            kept = kept[:max_size - len(SPECIALS)]
        return cls(list(SPECIALS) + kept)

    def __len__(self) -> int:
        return len(self._words)

    def __contains__(self, word: object) -> bool:
        return word in self._index

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Vocab) and self._words == other._words

    def __repr__(self) -> str:
        return f"Vocab({len(self)} words)"

    @property
    def words(self) -> tuple[str, ...]:
        return self._words

    def id(self, word: str) -> int:
        return self._index.get(word, UNK)

    def encode(self, words: Iterable[str]) -> list[int]:
        """Ids of the words, UNK for any word not in the vocabulary."""
        return [self._index.get(w, UNK) for w in words]

    def decode(self, ids: Iterable[int]) -> list[str]:
        out = []
        for i in ids:
            if not 0 <= int(i) < len(self._words):
                raise ValueError(f"word id {i} outside the vocabulary [0, {len(self._words)})")
            out.append(self._words[int(i)])
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "words": list(self._words)}

    @classmethod
    def from_dict(cls, data: Any, path: str | Path | None = None) -> "Vocab":
        """Inverse of to_dict; `path` only names the source file in error messages."""
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise InputError(path, f"not a vocabulary: expected a JSON object with format {FORMAT!r}")
        if data.get("version") != VERSION:
            raise InputError(path, f"vocabulary version {data.get('version')!r} unsupported "
                                   f"(expected {VERSION})")
        words = data.get("words")
        if not isinstance(words, list):
            raise InputError(path, "vocabulary 'words' must be a list of strings")
        try:
            return cls(words)
        except ValueError as e:
            raise InputError(path, str(e)) from None
