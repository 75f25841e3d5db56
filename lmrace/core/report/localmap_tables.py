"""Table I of the local-map study as Markdown (``localmap_stats.md``), beside the paper's."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from lmrace.core.report.paper import TABLE_I


def _num(value: object, digits: int = 2) -> str:
    if isinstance(value, float | np.floating):
        return "-" if not np.isfinite(value) else f"{float(value):.{digits}f}"
    return str(value)


def stats_markdown(
    rows: Sequence[Mapping[str, object]],
    driver: str,
    speed: float,
    laps: int,
    seed: int,
    min_map_length: float,
    error_percentile: float,
) -> str:
    """Table I as the paper prints it, the accuracy the paper did not measure, the paper's.

    Args:
        rows: the Table I rows (:data:`lmrace.core.extraction.STATS_COLUMNS`).
        driver, speed, laps, seed: how the scans were taken.
        min_map_length: maps shorter than this counted as empty (m).
        error_percentile: the percentile of the error columns (%).
    """
    lines = [
        "# Local map lengths (Table I)",
        "",
        f"Driver `{driver}` on the true centre line at {speed:g} m/s, "
        f"{laps} lap(s) per map, seed {seed}; one local map per planner step. "
        f"A map shorter than {min_map_length:g} m counts as empty.",
        "",
        "| map | scans | empty | mean ± std (m) | min, max (m) | visible (m) | projected (m) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['map']} | {r['n_scans']} | {r['n_empty']} | "
            f"{_num(r['mean_m'])} ± {_num(r['std_m'])} | "
            f"{_num(r['min_m'])}, {_num(r['max_m'])} | "
            f"{_num(r['visible_mean_m'])} | {_num(r['projected_mean_m'])} |"
        )
    lines += [
        "",
        "## Accuracy against the true track",
        "",
        "Distance of the local centre points (world frame, true pose) to the true centre "
        f"line, and width error; mean and p{error_percentile:g} over scans of the "
        "per-scan means (m).",
        "",
        "| map | centre mean | centre p95 | visible mean | visible p95 | projected mean "
        "| projected p95 | width (visible) | width (projected) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    keys = (
        "centre_err_mean_m", "centre_err_p95_m", "centre_err_visible_mean_m",
        "centre_err_visible_p95_m", "centre_err_projected_mean_m", "centre_err_projected_p95_m",
        "width_err_mean_m", "width_err_projected_mean_m",
    )  # fmt: skip
    for r in rows:
        lines.append(f"| {r['map']} | " + " | ".join(_num(r[k], 3) for k in keys) + " |")
    paper = [r for r in rows if str(r["map"]).casefold() in TABLE_I]
    if paper:
        lines += [
            "",
            "## The paper's Table I",
            "",
            "| map | mean ± std (m) | min, max (m) |",
            "|---|---:|---:|",
        ]
        for r in paper:
            mean, std, lo, hi = TABLE_I[str(r["map"]).casefold()]
            lines.append(f"| {r['map']} | {mean:.2f} ± {std:.2f} | {lo:.2f}, {hi:.2f} |")
    return "\n".join(lines) + "\n"
