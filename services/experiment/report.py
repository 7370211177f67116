"""The experiment's report: a table beside the paper's own numbers, Fig. 3 and Fig. 4 like figures."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from services.experiment.paper import PAPER, RUN_A_HEIGHT, WHEEL_DIAMETER_M
from services.experiment.trials import START_POSITION_SIGMA, START_YAW_SIGMA, TIME_LIMIT_S
from services.recorder.inspect import pyplot, save


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.0f} %"


def _mm(x: float | None) -> str:
    return "none" if x is None else f"{1000 * x:.0f} mm"


def _ratio(x: float | None) -> str:
    return "n/a" if x is None else f"{x / WHEEL_DIAMETER_M:.2f}"


def table_md(table: dict[str, dict[str, Any]]) -> str:
    methods = list(table)
    head = "| figure | paper: standard | paper: proposed | " + " | ".join(f"ours: {m}" for m in methods) + " |"
    sep = "| --- " * (3 + len(methods)) + "|"
    rows = [
        ("peak slip, 125 mm step, 0.25 m/s", "peak_slip", _pct),
        ("overall slip, same runs", "mean_slip", _pct),
        ("highest step climbed", "max_step_m", _mm),
        ("highest step / wheel diameter", "max_step_m", _ratio),
    ]
    lines = [head, sep]
    for label, key, fmt in rows:
        paper = [fmt(PAPER[m][key]) for m in ("standard", "proposed")]
        ours = [fmt(table[m][key]) for m in methods]
        lines.append(f"| {label} | " + " | ".join(paper + ours) + " |")
    climbs = [f"{table[m]['climbed_125mm']}/{table[m]['runs']}" for m in methods]
    lines.append("| runs that climbed 125 mm | yes | yes | " + " | ".join(climbs) + " |")
    return "\n".join(lines)


GOAL_RATIO = 182 / 125  # the paper's highest-step gain
GOAL_PEAK, GOAL_MEAN = 0.68, 0.37


def goals_md(table: dict[str, dict[str, Any]]) -> list[str]:
    """The issue's aims, each met or missed by how much, from the table alone."""
    std = table.get("standard", {}).get("max_step_m")
    others = {m: r for m, r in table.items() if m != "standard"}
    lines = ["## Against the goals", ""]
    if std is not None:
        off = round(1000 * (std - PAPER["standard"]["max_step_m"]))
        lines.append(
            f"- Calibration: the standard's highest step is {_mm(std)}, {off:+.0f} mm from the paper's 125 mm "
            f"({'within' if abs(off) <= 10 else 'outside'} the +-10 mm band)."
        )
    if not others or std is None:
        return lines
    best = max(others, key=lambda m: others[m]["max_step_m"] or 0.0)
    b = others[best]
    if b["max_step_m"] is None:
        lines.append(f"- No method other than the standard climbed any height; goal {GOAL_RATIO:.2f}x missed.")
    else:
        ratio, want = b["max_step_m"] / std, GOAL_RATIO * std
        verdict = "met" if ratio >= GOAL_RATIO else f"missed by {1000 * (want - b['max_step_m']):.0f} mm"
        lines.append(
            f"- Highest step: best is `{best}`, {_mm(b['max_step_m'])} = {ratio:.2f}x the standard's; "
            f"goal {GOAL_RATIO:.2f}x ({_mm(want)}): {verdict}."
        )
    for m, r in others.items():
        peak_v = "met" if r["peak_slip"] <= GOAL_PEAK else f"missed by {100 * (r['peak_slip'] - GOAL_PEAK):.0f} points"
        mean_v = "met" if r["mean_slip"] <= GOAL_MEAN else f"missed by {100 * (r['mean_slip'] - GOAL_MEAN):.0f} points"
        lines.append(
            f"- `{m}` on 125 mm: peak slip {_pct(r['peak_slip'])} (goal 68 %: {peak_v}), overall "
            f"{_pct(r['mean_slip'])} (goal 37 %: {mean_v}); climbed {r['climbed_125mm']}/{r['runs']}; "
            f"highest step {_mm(r['max_step_m'])}."
        )
    lines.append(
        "- What was tried: the calibration sweep (about 30 vehicle settings, standard only) is in "
        "docs/vehicle.md, Calibration; the estimator's conditioning and the per-wheel method, with why "
        "the paper's global c stalls this vehicle, are in docs/estimator.md."
    )
    return lines


def fig3(out: Path, result: dict[str, Any]) -> Path:
    plt = pyplot()
    methods = list(result["table"])
    fig, axes = plt.subplots(len(methods), 1, figsize=(9, 2.8 * len(methods)), sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], methods, strict=True):
        first = result["run_a"][m][0]
        fig_data = first["figure"]
        for i, s in enumerate(fig_data["slip"]):
            ax.plot(fig_data["t"], [100 * v for v in s], lw=0.8, label=f"wheel {i}")
        lo, hi = first["window_ticks"]
        ax.set(
            ylabel="slip ratio (%)",
            ylim=(-20, 105),
            title=f"{m}: peak {100 * first['peak_slip']:.0f} %, overall {100 * first['mean_slip']:.0f} % "
            f"while passing ({first['name']})",
        )
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(ncol=7, fontsize=7, loc="upper left")
    return save(fig, out / "fig3_slip.png", dpi=110)


def fig4(out: Path, result: dict[str, Any]) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 3.6))
    sign = -1.0 if result["direction"] == "backward" else 1.0
    face = result["step_distance"]
    ax.fill_between([sign * face, sign * (face + 1.0)], 0, RUN_A_HEIGHT, color="0.85", label="step")
    for m in result["table"]:
        pts = result["run_a"][m][0]["figure"]["track"]
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", ms=3, lw=0.8, label=m)
    ax.set(xlabel="x (m)", ylabel="body z (m)", title="Body track passing the 125 mm step, a point every 0.3 s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save(fig, out / "fig4_track.png", dpi=110)


def write_report(out: Path, result: dict[str, Any]) -> Path:
    figs = [fig3(out, result), fig4(out, result)]
    lines = [
        "# The paper's experiment in holostep",
        "",
        f"Reproduce: `{result['command']}`",
        "",
        f"{result['runs']} seeded starts per method and height "
        f"(start offset sigma {1000 * START_POSITION_SIGMA:.0f} mm,"
        f" yaw sigma {START_YAW_SIGMA:.2f} rad), approach {result['direction']}, 0.25 m/s, time limit "
        f"{TIME_LIMIT_S:.0f} s. Slip figures are medians over the starts of each run's peak and overall slip "
        "(eq. 6, ground truth) while the vehicle passes the step; a height counts as climbed when at least "
        "two thirds of its runs end on top, upright, within the time limit.",
        "",
        table_md(result["table"]),
        "",
        *[f"![{p.stem}]({p.name})" for p in figs],
        "",
        *goals_md(result["table"]),
        "",
        "## Run A: 125 mm step",
        "",
        "| run | climbed | time | peak slip | overall slip | c mean | c min | trajectory hash |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for runs in result["run_a"].values():
        for r in runs:
            lines.append(
                f"| {r['name']} | {'yes' if r['climbed'] else 'no'} | {r['time_s']:.2f} s | {_pct(r['peak_slip'])} | "
                f"{_pct(r['mean_slip'])} | {r['c_mean']:.3f} | {r['c_min']:.3f} | `{r['trajectory_hash']}` |"
            )
    lines += ["", "## Run B: height sweep", "", "| method | height | runs climbed |", "| --- | --- | --- |"]
    for m, b in result["run_b"].items():
        for h, climbed in b["heights"].items():
            lines.append(f"| {m} | {_mm(float(h))} | {sum(climbed)}/{len(climbed)} |")
    if result["twins"]:
        lines += [
            "",
            "## Distributed twins",
            "",
            "One distributed run per method (11 processes over Zenoh) beside its in-process twin:",
            "",
            "| run | in-process hash | distributed hash | equal |",
            "| --- | --- | --- | --- |",
        ]
        for t in result["twins"].values():
            lines.append(
                f"| {t['trial']} | `{t['inprocess_hash']}` | `{t['distributed_hash']}` | "
                f"{'yes' if t['equal'] else 'NO'} |"
            )
    lines += [
        "",
        "Every run's recording is `runs/<run>/recording.rrd` beside this report "
        "(`holostep inspect` reads it; not committed, the command above regenerates it).",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
