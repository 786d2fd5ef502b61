"""report.md of the evaluate stage: Table I, what each column means and how it was measured, the planted-gesture
detail of the demo corpus, and the figures and video by relative path (the report lives beside them).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import pandas as pd

from g2v.report.style import GROUND_TRUTH, system_label
from g2v.report.tables import format_number, table1_markdown

# The paper's Table I on the Trinity test set (Yazdian et al. 2022), for orientation: another corpus, another
# scale, so only the ordering between systems carries over.
PAPER_TABLE1 = ("Paper (Trinity test set): Gesture2Vec FGD 85.4, PPL_MT 118, Hellinger velocity 0.051, "
                "acceleration 0.065, diversity 0.527, BLEU-4 0.028; BT FGD 139.1, PPL_MT 26, 0.099, 0.165, "
                "0.774, 0.014.")


@dataclass
class ReportInfo:
    clips: list[str]
    seconds: float                  # test motion per system, all clips together
    fps: float
    chunk_len: int
    codebook_size: int
    bin_width: float
    max_values: dict[str, float]    # histogram range per kind (velocity, acceleration)
    fgd_window: int
    fgd_stride: int
    fgd_windows: int                # real windows FGD compares against
    dae: bool
    curve_stages: list[str] = field(default_factory=list)
    truth_token_agreement: float = math.nan  # share of test chunks whose recomputed token matches the chunk stage's

    def as_dict(self) -> dict:
        return asdict(self)


def _value(metrics: pd.DataFrame, system: str, metric: str) -> float:
    rows = metrics[(metrics["system"] == system) & (metrics["metric"] == metric)]
    return float(rows["value"].iloc[0]) if len(rows) else math.nan


def _notes(metrics: pd.DataFrame, info: ReportInfo) -> list[str]:
    codec = "DAE encoder" if info.dae else "features as they are (DAE disabled)"
    w = f"{info.bin_width:g}"
    lines = [
        f"- Jerk and acceleration: mean ± std over the {len(info.clips)} test clips of the per-clip average "
        f"magnitude (third and second differences of the joint positions × fps^n, mean over frames, then "
        f"joints), at {info.fps:g} fps.",
        f"- Hellinger vel. / acc.: distance between the system's and the ground truth's histograms of per-joint "
        f"speed (bins of {w} cm/s up to {info.max_values['velocity']:g}) and acceleration (bins of "
        f"{w} cm/s² up to {info.max_values['acceleration']:g}); values beyond the last edge are "
        "dropped, as in the GENEA evaluation.",
        f"- FGD: Fréchet distance between Gaussians of the FGD extractor's features of {info.fgd_window}-frame "
        f"windows every {info.fgd_stride} frames ({info.fgd_windows} windows per system).",
        f"- PPL_MT, diversity, BLEU-4: on VQ-VAE tokens of each system's motion (rotations -> standardiser -> "
        f"{codec} -> non-overlapping {info.chunk_len}-frame chunks -> codebook of {info.codebook_size}): "
        "perplexity of the token histogram, Hellinger distance to the ground truth's token histogram, and "
        "BLEU-4 of each clip's token sequence against the ground truth's (mean ± std over clips).",
    ]
    if not math.isnan(info.truth_token_agreement):
        lines.append(f"- The ground truth's tokens recomputed this way match the chunk stage's tokens on "
                     f"{100 * info.truth_token_agreement:.1f} % of the test chunks (the two paths differ only by "
                     "float rounding).")
    if "planted_rate" in set(metrics["metric"]):
        lines.append("- Planted rate (planted corpora only: the demo, or a folder with relation.json): share of trigger words at which the motion performs the "
                     "gesture the corpus planted there (g2v/demo/relation.py; the ground truth is the ceiling).")
    lines.append(f"- {system_label(GROUND_TRUTH)} is the reference row: its Hellinger distances, FGD and "
                 "diversity are 0 and its BLEU-4 is 1 by construction.")
    for kind, unit in (("velocity", "cm/s"), ("acceleration", "cm/s²")):
        share = _value(metrics, GROUND_TRUTH, f"{kind}_beyond_bins")
        if share > 0.05:
            lines.append(f"- {100 * share:.0f} % of the ground truth's per-joint {kind} values lie beyond "
                         f"{info.max_values[kind]:g} {unit} and are not in its histogram; raise "
                         f"`evaluate.hist_max_{kind}` to include them.")
    lines.append(f"- {PAPER_TABLE1}")
    return lines


def _planted_table(planted: Mapping[str, dict]) -> list[str]:
    gestures = sorted({g for d in planted.values() if d for g in d["per_gesture"]})
    if not gestures:
        return ["No planted-gesture events fall in the test clips."]
    lines = ["| System | events | " + " | ".join(gestures) + " |",
             "|:---|---:|" + "---:|" * len(gestures)]
    for s, d in planted.items():
        cells = [format_number(d["per_gesture"].get(g)) if d["per_gesture"].get(g) is not None else "-"
                 for g in gestures]
        lines.append(f"| {system_label(s)} | {d['n_events']} | " + " | ".join(cells) + " |")
    return lines


def _confusion_lines(planted: Mapping[str, dict]) -> list[str]:
    """Per system, what the detector saw at each planted gesture's trigger words (counts)."""
    lines = ["What the detector found at the trigger words of each planted gesture (counts; \"none\": no "
             "planted gesture there):", ""]
    for s, d in planted.items():
        if not d or not d.get("confusion"):
            continue
        parts = []
        for g, row in d["confusion"].items():
            cells = ", ".join(f"{k} {v}" for k, v in sorted(row.items(), key=lambda kv: (-kv[1], kv[0])))
            parts.append(f"{g}: {cells}")
        lines.append(f"- {system_label(s)}: " + "; ".join(parts))
    return lines + [""]


def _chosen_lines(chosen: Mapping[str, Mapping[str, dict]]) -> list[str]:
    rows = [(stage, param, c) for stage, params in chosen.items() for param, c in params.items()]
    if not rows:
        return []
    lines = ["## Sizes chosen from the data", "",
             "Params left at `auto` and what the rules of g2v/sizing.py picked for this corpus:", "",
             "| param | value | rule |", "|:---|---:|:---|"]
    lines += [f"| `{param}` | {c['value']} | {c['rule']} |" for _, param, c in rows]
    return lines + [""]


def report_markdown(metrics: pd.DataFrame, info: ReportInfo, *, figures: Mapping[str, str],
                    video: str | None = None, planted: Mapping[str, dict] | None = None,
                    chosen: Mapping[str, Mapping[str, dict]] | None = None) -> str:
    """The report; `figures` maps velocity / acceleration / codebook / curves to file names beside report.md."""
    md = ["# Gesture2Vec evaluation", "",
          f"Test clips: {', '.join(info.clips)} ({info.seconds:.1f} s of motion per system at {info.fps:g} fps).",
          "", "## Table I", "", table1_markdown(metrics), "", *_notes(metrics, info), ""]
    if planted:
        md += ["## Planted gestures", "", "Share of each planted gesture's trigger events performed, per system:",
               "", *_planted_table(planted), "", *_confusion_lines(planted)]
    md += _chosen_lines(chosen or {})
    if "velocity" in figures or "acceleration" in figures:
        md += ["## Kinematics", ""]
        for key, caption in (("velocity", "Joint speed"), ("acceleration", "Joint acceleration")):
            if key in figures:
                md += [f"![{caption} histograms]({figures[key]})", ""]
    if "codebook" in figures:
        md += ["## Codebook usage", "", f"![Codebook usage]({figures['codebook']})", ""]
    if "curves" in figures:
        md += ["## Training curves", "", f"Stages: {', '.join(info.curve_stages)}.", "",
               f"![Training curves]({figures['curves']})", ""]
    if video is not None:
        md += ["## Video", ""]
        # Markdown viewers embed a GIF as an image; an MP4 is a link.
        md += [f"![Stick figures]({video})" if video.endswith(".gif") else
               f"Stick figures of the ground truth, the proposed model and BT: [{video}]({video})", ""]
    return "\n".join(md)
