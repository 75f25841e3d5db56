"""A frontier's files (``lmrace frontier``): every run, the best safe settings, figures.

* ``frontier.csv``: every run (road mu, planner, knob setting and variant, track, seed,
  laps, lap time, lateral acceleration p99);
* ``best.csv`` and ``frontier.md``: per road mu, planner and track, the best safe setting,
  its lap time and lateral acceleration, the physical limit and the gap to it, and for the
  local two-stage planner the gap to the global two-stage planner's best safe lap;
* ``frontier_<map>_mu<road>.png``: lap time (completed laps) and completion rate against
  the setting, one line per planner and variant, the physical limit dashed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from lmrace.core.frontier import variant_text
from lmrace.core.io import write_text_atomic
from lmrace.core.report.figures import _pyplot, _save
from lmrace.core.results import DECIMALS, dict_rows_text

Result = tuple[float, str, tuple[str, ...], list[dict[str, object]], list[dict[str, object]]]
"""(road mu, planner, swept keys (the knob's first), summary rows, best rows) of one
planner at one road mu."""
LOCAL, GLOBAL = "local-two-stage", "global-two-stage"


def write_frontier(
    results: Sequence[Result], limits: Mapping[tuple[str, float], float], out: Path
) -> list[Path]:
    """Write the frontier's files into ``out``; return the paths (``frontier.md`` first)."""
    out = Path(out)
    runs: list[dict[str, object]] = []
    best: list[dict[str, object]] = []
    for mu, _planner, keys, rows, picks in results:
        for row in rows:
            runs.append({"road_mu": mu, "knob": keys[0], "setting": row[keys[0]],
                         "variant": variant_text(row, keys),
                         **{k: v for k, v in row.items() if k not in keys}})  # fmt: skip
        for pick in picks:
            limit = limits.get((str(pick["map"]), mu), math.nan)
            time = float(pick["lap_time_s"])  # type: ignore[arg-type]
            best.append({"road_mu": mu, "knob": keys[0], **pick, "limit_s": limit,
                         "gap_to_limit_pct": 100.0 * (time - limit) / limit})  # fmt: skip
    for row in best:
        if row["planner"] == LOCAL:
            ref = [b for b in best if b["planner"] == GLOBAL and b["map"] == row["map"]
                   and b["road_mu"] == row["road_mu"]]  # fmt: skip
            g = float(ref[0]["lap_time_s"]) if ref else math.nan  # type: ignore[arg-type]
            row["gap_to_global_pct"] = 100.0 * (float(row["lap_time_s"]) - g) / g  # type: ignore[arg-type]
    written = [write_text_atomic(out / "frontier.md", frontier_markdown(best))]
    written.append(write_text_atomic(out / "frontier.csv", dict_rows_text(runs, (), DECIMALS)))
    written.append(write_text_atomic(out / "best.csv", dict_rows_text(best, (), DECIMALS)))
    for mu in sorted({r["road_mu"] for r in runs}):
        for map_name in sorted({str(r["map"]) for r in runs}):
            sel = [r for r in runs if r["road_mu"] == mu and r["map"] == map_name]
            limit = limits.get((map_name, mu), math.nan)
            written.append(plot_frontier(sel, map_name, mu, limit,
                                         out / f"frontier_{map_name}_mu{mu:g}.png"))  # fmt: skip
    return written


def _num(value: object, digits: int = 2) -> str:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "-"
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def frontier_markdown(best: Sequence[Mapping[str, object]]) -> str:
    """The best-safe-setting table as Markdown."""
    lines = [
        "# Best safe settings on physical friction", "",
        "Saturating tyres, road friction `road mu`; each planner's knob swept, the fastest "
        "setting that completed every lap of every seed kept; `limit` is the raceline's "
        "planned flying lap at the road friction. A best setting that is the largest "
        "tried may not be the planner's limit (try larger `--values`).", "",
        "| road mu | planner | map | knob = best setting | lap (s) | a_y p99 (m/s^2) | laps "
        "| limit (s) | gap to limit | local vs global |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in best:
        setting = "none safe" if r["setting"] is None else f"{r['knob']} = {r['setting']}"
        if r["setting"] is not None and r.get("variant"):
            setting += f" ({r['variant']})"
        if r.get("at_top"):
            setting += ", the largest tried"
        vs_global = r.get("gap_to_global_pct")
        vs_global_text = "-" if vs_global is None else f"{_num(vs_global, 1)} %"
        lines.append(
            f"| {r['road_mu']:g} | {r['planner']} | {r['map']} | {setting} | "
            f"{_num(r['lap_time_s'])} | {_num(r['lat_acc_p99_mps2'], 1)} | {r['laps']} | "
            f"{_num(r['limit_s'])} | {_num(r['gap_to_limit_pct'], 1)} % | {vs_global_text} |"
        )
    return "\n".join(lines) + "\n"


def plot_frontier(
    rows: Sequence[Mapping[str, object]], map_name: str, road_mu: float, limit: float, out: Path
) -> Path:
    """Lap time and completion against each planner's setting on one track and road mu."""
    plt = _pyplot()
    fig, (ax_t, ax_c) = plt.subplots(2, 1, figsize=(7.5, 6.5))
    lines = sorted({(str(r["planner"]), str(r.get("variant", ""))) for r in rows})
    for planner, variant in lines:
        sel = [r for r in rows if r["planner"] == planner and str(r.get("variant", "")) == variant]
        name = f"{planner}, {variant}" if variant else planner
        values = sorted({str(r["setting"]) for r in sel}, key=float)
        times, done = [], []
        for v in values:
            runs = [r for r in sel if str(r["setting"]) == v]
            finite = [float(r["lap_time_s"]) for r in runs if _num(r["lap_time_s"]) != "-"]  # type: ignore[arg-type]
            times.append(float(np.mean(finite)) if finite else math.nan)
            done.append(float(np.mean([float(r["completion"]) for r in runs])))  # type: ignore[arg-type]
        x = np.arange(len(values))
        ax_t.plot(x, times, "o-", label=f"{name} ({sel[0]['knob']})")
        ax_c.plot(x, done, "o-", label=name)
        for xi, v in zip(x, values, strict=True):
            ax_c.annotate(v, (xi, done[xi]), fontsize=6, textcoords="offset points",
                          xytext=(0, 4))  # fmt: skip
    if limit == limit:
        ax_t.axhline(limit, color="black", ls="--", lw=1, label=f"physical limit {limit:.2f} s")
    ax_t.set_ylabel("mean lap time of completed laps (s)")
    ax_c.set_ylabel("completion rate")
    ax_c.set_xlabel("setting of each planner's knob, mildest first")
    ax_c.set_ylim(-0.05, 1.1)
    for ax in (ax_t, ax_c):
        ax.grid(alpha=0.3)
    ax_t.legend(fontsize=7)
    ax_t.set_title(f"{map_name}, road mu {road_mu:g} (saturating tyres)")
    return _save(fig, out)
