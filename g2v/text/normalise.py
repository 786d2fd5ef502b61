"""Word normalisation: the one rule that turns a transcript word into vocabulary pieces.

The rule follows the released Gesture2Vec code (lower case, apostrophes removed, other characters to
spaces, whitespace collapsed) with two deliberate differences:

- The released code keeps ``, . ! ?`` as tokens of their own ("do." -> "do ."); here every punctuation
  mark becomes a space ("do." -> "do"), so sentence marks never enter the vocabulary.
- Accents are folded before filtering ("café" -> "cafe"); the released code drops accented letters
  ("café" -> "caf").

What callers get from :func:`normalise_word`:

- ``""`` for a word with no letters or digits ("--", "...", "'"): callers drop it.
- one piece for an ordinary word ("Don't" -> "dont", "I'm" -> "im", "2023" -> "2023").
- several pieces separated by single spaces when punctuation sits inside a word
  ("well-known" -> "well known", "3.5" -> "3 5", "New_York" -> "new york"); callers that need one
  token per piece split on " " (see ``g2v.text.transcripts.words_table``).

Only ASCII letters and digits survive: letters outside Latin script (after accent folding) become
spaces, like the released code.
"""
from __future__ import annotations

import re
import unicodedata

# Straight and typographic apostrophes; removing them (not spacing them) keeps contractions whole.
_APOSTROPHES = re.compile("['\u2018\u2019\u02bc\u0060\u00b4]")
_NOT_ALNUM = re.compile(r"[^a-z0-9]+")


def _fold_accents(text: str) -> str:
    decomposed = unicodedata.normalize("NFKD", text)
    return "".join(ch for ch in decomposed if not unicodedata.combining(ch))


def normalise_word(w: str) -> str:
    """Case-fold `w` ("ß" -> "ss"), drop apostrophes, turn other non-alphanumeric runs into one space.

    Returns "" when nothing alphanumeric is left, or space-separated pieces (see the module docstring).
    """
    text = _fold_accents(w.casefold())
    text = _APOSTROPHES.sub("", text)
    text = _NOT_ALNUM.sub(" ", text)
    return text.strip()
