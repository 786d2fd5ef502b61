"""The paper's Table I from the evaluate stage's metrics: systems as rows, one column per metric, as Markdown for
report.md, as records for the Prefect table artifact and as plain text for the terminal (`g2v report`).

metrics.parquet, the one input here: system, metric, value, std (NaN where a metric has no spread over clips).
"""
from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from g2v import pipeline
from g2v.report.style import METRIC_COLUMNS, system_label

DASH = "-"


def check_metrics(metrics: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in ("system", "metric", "value", "std") if c not in metrics.columns]
    if missing:
        raise ValueError(f"metrics table lacks columns {missing} (has {list(metrics.columns)})")
    dup = metrics.duplicated(["system", "metric"])
    if dup.any():
        row = metrics[dup].iloc[0]
        raise ValueError(f"metric {row['metric']!r} appears twice for system {row['system']!r}")
    return metrics


def table_columns(metrics: pd.DataFrame) -> list[str]:
    """Table I's metric ids present in `metrics`, in the paper's column order."""
    have = set(metrics["metric"])
    return [m for m in METRIC_COLUMNS if m in have]


def _systems(metrics: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(metrics["system"]))  # first-appearance order: the stage's order


def format_number(v: float | None) -> str:
    """Three significant digits (no more than whole numbers above 100); NaN or None as a dash.

    Small values keep their significant digits (an FGD of 0.0021 is not 0.002) and go to scientific notation
    only below 0.001; below 1e-9 a value prints as 0.
    """
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return DASH
    v = float(v)
    a = abs(v)
    if a < 1e-9:
        return "0"  # rounding residue of a quantity that is 0 by construction (the reference row's FGD)
    if a < 1:
        return f"{v:.3g}" if a >= 1e-3 else f"{v:.1e}"
    decimals = 2 if a < 10 else 1 if a < 100 else 0
    return f"{v:.{decimals}f}"


def format_cell(value: float | None, std: float | None) -> str:
    text = format_number(value)
    if text != DASH and std is not None and not (isinstance(std, float) and math.isnan(std)):
        text += f" ± {format_number(std)}"
    return text


def _lookup(metrics: pd.DataFrame) -> dict[tuple[str, str], tuple[float, float]]:
    return {(r.system, r.metric): (float(r.value), float(r.std)) for r in metrics.itertuples(index=False)}


def _header(metric: str) -> str:
    name, unit, better = METRIC_COLUMNS[metric]
    arrow = {"lower": " ↓", "higher": " ↑"}.get(better, "")
    return f"{name} ({unit}){arrow}" if unit else f"{name}{arrow}"


def table1_cells(metrics: pd.DataFrame) -> tuple[list[str], list[list[str]]]:
    """(headers, rows of formatted cells), the first column the system's label."""
    check_metrics(metrics)
    cols = table_columns(metrics)
    values = _lookup(metrics)
    rows = [[system_label(s)] + [format_cell(*values.get((s, m), (math.nan, math.nan))) for m in cols]
            for s in _systems(metrics)]
    return ["System"] + [_header(m) for m in cols], rows


def table1_markdown(metrics: pd.DataFrame) -> str:
    headers, rows = table1_cells(metrics)
    lines = ["| " + " | ".join(headers) + " |",
             "|" + "|".join([":---"] + ["---:"] * (len(headers) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def table1_text(metrics: pd.DataFrame) -> str:
    """Aligned plain text: the label left-aligned, numbers right-aligned."""
    headers, rows = table1_cells(metrics)
    widths = [max(len(r[i]) for r in [headers] + rows) for i in range(len(headers))]

    def line(cells: list[str]) -> str:
        return "  ".join(c.ljust(widths[0]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(cells))

    return "\n".join([line(headers), "  ".join("-" * w for w in widths)] + [line(r) for r in rows])


def table1_records(metrics: pd.DataFrame) -> list[dict]:
    """One dict per system for a table artifact: label, then each metric's value (and std where it has one),
    rounded to 4 significant digits; NaN as None (JSON has no NaN)."""
    check_metrics(metrics)
    cols = table_columns(metrics)
    values = _lookup(metrics)

    def clean(v: float) -> float | None:
        return None if math.isnan(v) else float(f"{v:.4g}")

    out = []
    for s in _systems(metrics):
        row: dict = {"system": system_label(s)}
        for m in cols:
            v, sd = values.get((s, m), (math.nan, math.nan))
            row[m] = clean(v)
            if not math.isnan(sd):
                row[f"{m}_std"] = clean(sd)
        out.append(row)
    return out


def print_report(evaluate_dir: Path) -> str:
    """Table I as text and where the full report is, from a finished evaluate artifact directory."""
    evaluate_dir = Path(evaluate_dir)
    path = pipeline.path(evaluate_dir, "evaluate", "metrics")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no metrics here; is {evaluate_dir} a finished evaluate artifact?")
    metrics = pd.read_parquet(path)
    report = pipeline.path(evaluate_dir, "evaluate", "report")
    lines = [table1_text(metrics), ""]
    lines.append(f"report: {report}" if report.is_file() else f"report: (none; {report} is missing)")
    return "\n".join(lines)
