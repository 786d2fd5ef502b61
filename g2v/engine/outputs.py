"""After a stage's run(ctx): did it write exactly what g2v/pipeline.py's catalog (WRITES) declares?

A file nobody declared is a file no later stage can find by name and that README's table does not mention; a
declared file that is missing is a stage that forgot it, which would otherwise surface as a FileNotFoundError
in some later stage. A Parquet table is also held to its declared columns, in order (read from the footer
only; a table with no rows may have none, since pandas writes no columns for an empty frame built from rows).
"""
from __future__ import annotations

import re
from pathlib import Path

from g2v.engine.contents import MANIFEST
from g2v.pipeline import Output, Stage


def _pattern(o: Output) -> re.Pattern:
    text = re.escape(o.path).replace(re.escape("{clip}"), "[^/]+").replace(re.escape("**"), ".+")
    return re.compile(text)


def output_problems(stage: Stage, folder: Path) -> list[str]:
    """Empty when the folder holds exactly the stage's declared outputs; else one line per problem."""
    written = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    written = [w for w in written if w != MANIFEST]
    patterns = [(o, _pattern(o)) for o in stage.outputs]
    problems, seen = [], set()
    for w in written:
        hits = [o for o, rx in patterns if rx.fullmatch(w)]
        if not hits:
            problems.append(f"wrote {w}, which is not a declared output")
            continue
        seen.add(hits[0].name)
        if hits[0].columns and w.endswith(".parquet"):
            problems += _columns(hits[0], folder / w, w)
    for o in stage.outputs:
        # One file per clip may be none (no test clips); a folder of files likewise.
        if not o.optional and o.name not in seen and "{" not in o.path and "**" not in o.path:
            problems.append(f"did not write {o.path} (output '{o.name}')")
    return problems


def _columns(o: Output, path: Path, rel: str) -> list[str]:
    import pyarrow.parquet as pq
    f = pq.ParquetFile(path)
    names = list(f.schema_arrow.names)
    if f.metadata.num_rows == 0 or names == list(o.columns):
        return []
    return [f"{rel}: columns {names}, declared {list(o.columns)}"]
