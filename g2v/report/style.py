"""How systems and metrics are named and coloured in the report: one place, so that the table, every plot and
the video agree.

System ids are the evaluate stage's (the stage names they come from); unknown ids fall back to the id itself and
a colour from the matplotlib cycle, so a new baseline shows up without touching this file.
"""
from __future__ import annotations

GROUND_TRUTH = "ground_truth"

SYSTEM_LABELS: dict[str, str] = {
    "ground_truth": "Ground truth",
    "proposed": "Gesture2Vec (proposed)",
    "baseline_bt": "BT (Yoon et al. 2019)",
    "baseline_mean": "Mean pose",
    "baseline_random": "Random chunks",
}

SYSTEM_COLOURS: dict[str, str] = {
    "ground_truth": "#333333",
    "proposed": "#1f77b4",
    "baseline_bt": "#ff7f0e",
    "baseline_mean": "#2ca02c",
    "baseline_random": "#9467bd",
}

_FALLBACK_COLOURS = ("#d62728", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")

# Table I's columns: metric id -> (header, unit or "", arrow saying which way is better or "").
METRIC_COLUMNS: dict[str, tuple[str, str, str]] = {
    "jerk": ("Jerk", "cm/s^3", ""),
    "acceleration": ("Acceleration", "cm/s^2", ""),
    "hellinger_velocity": ("Hellinger vel.", "", "lower"),
    "hellinger_acceleration": ("Hellinger acc.", "", "lower"),
    "fgd": ("FGD", "", "lower"),
    "ppl_mt": ("PPL_MT", "", "higher"),
    "diversity": ("Diversity", "", "lower"),
    "bleu4": ("BLEU-4", "", "higher"),
    "planted_rate": ("Planted rate", "", "higher"),
}


def system_label(system: str) -> str:
    return SYSTEM_LABELS.get(system, system)


def system_colour(system: str, position: int = 0) -> str:
    """The system's colour; `position` (its index among the systems shown) picks one for an unknown id."""
    return SYSTEM_COLOURS.get(system, _FALLBACK_COLOURS[position % len(_FALLBACK_COLOURS)])
