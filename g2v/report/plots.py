"""The report's figures as PNG files: kinematic histograms of every system over the ground truth, codebook usage
and training curves.

Figures are built on matplotlib's object API with the Agg canvas (`Figure` + `FigureCanvasAgg`), never through
pyplot: nothing global changes (no backend switch, no open-figure registry), so the stage can run inside any
process, with or without a display.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator, NullFormatter

from g2v.report.style import GROUND_TRUTH, system_colour, system_label

DPI = 110


def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png", dpi=DPI)
    return path


def plot_histograms(counts: Mapping[str, np.ndarray], edges: np.ndarray, path: Path, *, title: str,
                    xlabel: str) -> Path:
    """Normalised histograms (share of joint-frames per bin) of every system, the ground truth shaded beneath.

    counts: system -> (B,) raw counts over the same `edges` (B + 1,); a system whose counts are all zero (every
    value beyond the last edge) is listed in the legend but not drawn.
    """
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2:
        raise ValueError(f"edges must be 1-D with at least 2 entries, got shape {edges.shape}")
    for system, c in counts.items():
        if np.shape(c) != (len(edges) - 1,):
            raise ValueError(f"{system}: {np.size(c)} counts for {len(edges) - 1} bins")
    fig = _new_figure(7.0, 3.6)
    ax = fig.add_subplot()
    smallest, last = 1.0, edges[1]
    for i, (system, c) in enumerate(counts.items()):
        c = np.asarray(c, dtype=np.float64)
        label = system_label(system)
        if c.sum() <= 0:
            ax.plot([], [], color=system_colour(system, i), label=f"{label} (no values in range)")
            continue
        share = c / c.sum()
        smallest = min(smallest, float(share[share > 0].min()))
        last = max(last, float(edges[np.flatnonzero(share)[-1] + 1]))
        if system == GROUND_TRUTH:
            ax.stairs(share, edges, fill=True, color="#c8c8c8", label=label, zorder=1)
        else:
            ax.stairs(share, edges, color=system_colour(system, i), lw=1.4, label=label, zorder=2)
    # Log shares: a system stuck in one bin (a held pose) would otherwise flatten everyone else, and the tails
    # are where systems differ. The x axis ends where the last system's values do.
    ax.set_yscale("log")
    ax.set_ylim(smallest / 2, 1.5)
    ax.set_xlim(edges[0], min(edges[-1], last + (edges[1] - edges[0])))
    ax.set_xlabel(xlabel)
    ax.set_ylabel("share of joint-frames per bin")
    ax.set_title(title)
    ax.grid(alpha=0.25, which="major")
    ax.legend(frameon=False, fontsize=8)
    return _save(fig, path)


def plot_codebook_usage(tokens: Mapping[str, np.ndarray], codebook_size: int, path: Path, *,
                        reference: str = GROUND_TRUTH) -> Path:
    """Token usage of each system (shares of its chunks), codes ranked by how often `reference` uses them.

    Ranking by the reference makes the plot readable at any codebook size: a system that matches the ground
    truth follows its decreasing profile; one that collapses onto a few codes shows isolated spikes.
    """
    if reference not in tokens:
        raise ValueError(f"no tokens for the reference system {reference!r}")
    if codebook_size < 1:
        raise ValueError(f"codebook_size must be >= 1, got {codebook_size}")
    shares = {}
    for system, t in tokens.items():
        t = np.asarray(t).ravel()
        if t.size == 0:
            raise ValueError(f"{system}: no tokens")
        if t.min() < 0 or t.max() >= codebook_size:
            raise ValueError(f"{system}: tokens outside [0, {codebook_size})")
        shares[system] = np.bincount(t, minlength=codebook_size) / t.size
    ref = shares[reference]
    # Stable sort on -share keeps ties in code order, so the plot is deterministic.
    order = np.argsort(-ref, kind="stable")
    used = {s: int((v > 0).sum()) for s, v in shares.items()}
    rank = np.arange(codebook_size)
    fig = _new_figure(7.0, 3.4)
    ax = fig.add_subplot()
    ax.bar(rank, ref[order], width=1.0, color="#bbbbbb",
           label=f"{system_label(reference)} ({used[reference]} codes used)", zorder=1)
    for i, (system, v) in enumerate(shares.items()):
        if system == reference:
            continue
        ax.step(rank, v[order], where="mid", color=system_colour(system, i), lw=1.2,
                label=f"{system_label(system)} ({used[system]} codes used)", zorder=2)
    ax.set_xlim(-0.5, codebook_size - 0.5)
    ax.set_xlabel(f"code, ranked by {system_label(reference).lower()} usage (codebook of {codebook_size})")
    ax.set_ylabel("share of chunks")
    ax.set_title("Codebook usage on the test clips")
    ax.grid(alpha=0.25)
    handles, labels = ax.get_legend_handles_labels()
    # The reference's bars first in the legend, as in the plot (matplotlib lists lines before bars).
    first = [i for i, h in enumerate(handles) if not hasattr(h, "get_xydata")]
    order = first + [i for i in range(len(handles)) if i not in first]
    ax.legend([handles[i] for i in order], [labels[i] for i in order], frameon=False, fontsize=8)
    return _save(fig, path)


# Loss-like columns come first in a panel's title; ppl and the rest follow.
_PREFERRED_PAIRS = ("loss", "recon")


def curve_pairs(curve: pd.DataFrame) -> list[str]:
    """Suffixes s with both train_s and val_s columns, loss-like first (train-only and val-only columns are
    left out: a panel compares the two splits)."""
    suffixes = [c[len("train_"):] for c in curve.columns if c.startswith("train_")]
    pairs = [s for s in suffixes if f"val_{s}" in curve.columns]
    return sorted(pairs, key=lambda s: (_PREFERRED_PAIRS.index(s) if s in _PREFERRED_PAIRS else len(_PREFERRED_PAIRS)))


def _positive(values: np.ndarray) -> bool:
    v = values[np.isfinite(values)]
    return v.size > 0 and bool((v > 0).all())


def plot_training_curves(curves: Mapping[str, pd.DataFrame], path: Path, *, columns: int = 3) -> Path:
    """One panel per stage and train/val pair (train_loss/val_loss, train_recon/val_recon, ...), by epoch.

    Losses spanning more than a decade are drawn on a log axis; a panel whose values are all NaN (the VAE
    ablation's perplexity before KMeans, say) says so instead of drawing nothing.
    """
    panels = [(stage, s, curve) for stage, curve in curves.items() for s in curve_pairs(curve)]
    if not panels:
        raise ValueError("no training curve has a train_*/val_* pair of columns to plot")
    cols = min(columns, len(panels))
    rows = -(-len(panels) // cols)
    fig = _new_figure(3.3 * cols, 2.5 * rows)
    for k, (stage, s, curve) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, k + 1)
        epoch = curve["epoch"].to_numpy() if "epoch" in curve.columns else np.arange(1, len(curve) + 1)
        train = curve[f"train_{s}"].to_numpy(dtype=np.float64)
        val = curve[f"val_{s}"].to_numpy(dtype=np.float64)
        if not (np.isfinite(train).any() or np.isfinite(val).any()):
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes, color="#777777")
        else:
            ax.plot(epoch, train, marker="o", ms=2.5, lw=1.3, color="#1f77b4", label="train")
            ax.plot(epoch, val, marker="o", ms=2.5, lw=1.3, color="#d62728", label="validation")
            both = np.concatenate([train, val])
            finite = both[np.isfinite(both)]
            if _positive(both) and finite.max() > 10 * finite.min():
                ax.set_yscale("log")
                ax.yaxis.set_minor_formatter(NullFormatter())  # labelled decades only: minor labels crowd
            best = int(np.nanargmin(val)) if s in _PREFERRED_PAIRS and np.isfinite(val).any() else None
            if best is not None:
                ax.axvline(epoch[best], color="#999999", lw=0.8, ls="--")
            ax.legend(frameon=False, fontsize=7)
        ax.set_title(f"{stage}: {s}", fontsize=9)
        ax.set_xlabel("epoch", fontsize=8)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.25)
    return _save(fig, path)
