"""OTB-style precision and success plots."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .metrics import PRECISION_THRESHOLDS, SUCCESS_THRESHOLDS, SequenceScore  # noqa: E402


def plot_curves(scores: dict[str, dict[str, SequenceScore]], out_dir: Path, title: str = "UAV123") -> None:
    """Write ``precision.png`` and ``success.png`` averaged over sequences.

    Parameters
    ----------
    scores : {tracker: {sequence: SequenceScore}}
    out_dir : Path
    title : str
        Dataset name shown in the titles.
    """
    curves = {}
    for name, per_seq in scores.items():
        if per_seq:
            curves[name] = (np.mean([s.precision_curve for s in per_seq.values()], axis=0),
                            np.mean([s.success_curve for s in per_seq.values()], axis=0))
    n_seq = max((len(v) for v in scores.values()), default=0)
    specs = (
        ("precision.png", 0, PRECISION_THRESHOLDS, "Location error threshold (px)", "Precision",
         lambda c: c[20], f"Precision plots of OPE on {title} ({n_seq} sequences)"),
        ("success.png", 1, SUCCESS_THRESHOLDS, "Overlap threshold", "Success rate",
         lambda c: float(np.mean(c)), f"Success plots of OPE on {title} ({n_seq} sequences)"),
    )
    for fname, idx, xs, xlabel, ylabel, summary, plot_title in specs:
        fig, ax = plt.subplots(figsize=(6, 5), dpi=100)
        ranked = sorted(curves.items(), key=lambda kv: -summary(kv[1][idx]))
        for name, c in ranked:
            ax.plot(xs, c[idx], linewidth=2, label=f"{name} [{summary(c[idx]):.3f}]")
        ax.set_xlim(xs[0], xs[-1])
        ax.set_ylim(0, 1.0)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(plot_title)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="lower right" if idx == 0 else "lower left", fontsize=9)
        fig.tight_layout()
        fig.savefig(out_dir / fname)
        plt.close(fig)
