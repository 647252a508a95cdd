"""What a campaign writes: campaign.json (per criterion the pass rate, mean, p5/p50/p95 and
the worst run; one row per run), campaign.md and its rich table, the distributions' PNGs.

Nothing here reads a clock: the same runs always give the same bytes (keys sorted, floats
rounded to ``DECIMALS`` places, runs ordered by id).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocapnav.analysis.experiments import EFFICIENCY, OSCILLATION
from mocapnav.campaign.runner import DURATION

DECIMALS = 6
OVERSHOOT = "max waypoint overshoot (m)"


def clean(x: Any) -> Any:
    """JSON-ready and stable: floats rounded (non-finite -> null), numpy scalars as Python
    ones, tuples as lists."""
    if isinstance(x, dict):
        return {str(k): clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [clean(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return round(f, DECIMALS) + 0.0 if math.isfinite(f) else None
    return x


def _worst_rule(threshold: str | None) -> str:
    """Which end of a criterion is the worst: ``<= X`` the largest, ``>= X`` the smallest,
    ``true`` or ``= N`` the first failing run; a measure without threshold its largest."""
    if threshold is None or threshold.startswith("<="):
        return "max"
    if threshold.startswith(">="):
        return "min"
    return "fail"


def _measures(row: dict) -> list[tuple[str, str | None, Any, bool | None]]:
    """(metric, threshold, measured, passed) of one run: its checks, then the measures
    without a threshold (duration; path efficiency, oscillation and overshoot when no check
    has them)."""
    out = [(c["metric"], c["threshold"], c["measured"], c["passed"]) for c in row["checks"]]
    names = {m for m, *_ in out}
    if "duration_s" in row:
        out.append((DURATION, None, row["duration_s"], None))
        for name, key in ((EFFICIENCY, "path_efficiency"), (OSCILLATION, "oscillation_hz"),
                          (OVERSHOOT, "overshoot_m")):
            if name not in names and key in row:
                out.append((name, None, row[key], None))
    return out


def criteria(rows: Sequence[dict]) -> list[dict]:
    """Per group (mission or experiment), override set and criterion: the statistics."""
    table: dict[tuple, dict] = {}
    for row in rows:   # rows are ordered by id: "first" is the lowest id
        for metric, threshold, measured, passed in _measures(row):
            key = (row["group"], row.get("set"), metric)
            c = table.setdefault(key, {"group": row["group"], "set": row.get("set"),
                                       "metric": metric, "threshold": threshold,
                                       "runs": [], "values": [], "passed": []})
            c["runs"].append(row["id"])
            c["values"].append(measured)
            c["passed"].append(passed)
    return [_stats(c) for c in table.values()]


def _stats(c: dict) -> dict:
    vals, runs, passed = c["values"], c["runs"], c["passed"]
    numeric = [(float(v), r) for v, r in zip(vals, runs)
               if isinstance(v, (int, float, np.number)) and not isinstance(v, (bool, np.bool_))
               and v is not None and math.isfinite(float(v))]
    rule = _worst_rule(c["threshold"])
    out = {"group": c["group"], "set": c["set"], "metric": c["metric"],
           "threshold": c["threshold"], "n": len(vals)}
    judged = [p for p in passed if p is not None]
    out["pass_rate"] = sum(bool(p) for p in judged) / len(judged) if judged else None
    if numeric:
        x = np.array([v for v, _ in numeric])
        p5, p50, p95 = np.percentile(x, [5, 50, 95])
        out.update(mean=float(x.mean()), p5=float(p5), p50=float(p50), p95=float(p95))
    elif all(isinstance(v, (bool, np.bool_)) for v in vals) and vals:
        out.update(mean=sum(bool(v) for v in vals) / len(vals), p5=None, p50=None, p95=None)
    else:
        out.update(mean=None, p5=None, p50=None, p95=None)
    worst = None
    if rule == "fail":
        bad = [(r, v) for r, v, p in zip(runs, vals, passed) if p is False]
        worst = {"run": bad[0][0], "value": bad[0][1]} if bad else None
    elif numeric:
        pick = max if rule == "max" else min
        v, r = pick(numeric, key=lambda t: t[0])     # the first of equals: the lowest id
        worst = {"run": r, "value": v}
    if rule != "fail" and any(p is False for p in passed):
        fails = [(r, v) for r, v, p in zip(runs, vals, passed) if p is False and v is None]
        if fails and worst is None:
            worst = {"run": fails[0][0], "value": None}
    out["worst"] = worst
    return out


def fired_totals(rows: Sequence[dict]) -> dict[str, dict[str, int]]:
    """Per failsafe or check: in how many runs it fired, and how often in all."""
    runs: Counter[str] = Counter()
    total: Counter[str] = Counter()
    for row in rows:
        for k, n in row.get("fired", {}).items():
            runs[k] += 1
            total[k] += n
    return {k: {"runs": runs[k], "times": total[k]} for k in sorted(runs)}


def document(definition: dict, rows: Sequence[dict], planned: int, complete: bool) -> dict:
    rows = sorted(rows, key=lambda r: r["id"])
    passed = sum(1 for r in rows if r["passed"])
    failing = Counter(r["reason"] if not r["completed"] else "criteria"
                      for r in rows if not r["passed"])
    doc = {"campaign": definition, "complete": complete, "runs_planned": planned,
           "runs_done": len(rows), "runs_passed": passed,
           "pass_rate": passed / len(rows) if rows else None,
           "failing": dict(sorted(failing.items())),
           "criteria": criteria(rows), "fired": fired_totals(rows), "runs": rows}
    if definition.get("faults") is not None:
        doc["faults"] = fault_totals(rows)
    return doc


def fault_totals(rows: Sequence[dict]) -> dict:
    """A fault campaign's totals: faults injected (and drawn past the flight's end) by kind,
    outcomes by reason and exit code, unsafe runs and unsafe outcomes by kind."""
    injected: Counter[str] = Counter()
    missed: Counter[str] = Counter()
    for r in rows:
        for f in r.get("faults", []):
            (injected if f["injected"] else missed)[f["kind"]] += 1
    unsafe = [r for r in rows if r.get("unsafe")]
    return {"injected": dict(sorted(injected.items())),
            "after_the_end": dict(sorted(missed.items())),
            "reasons": dict(sorted(Counter(r["reason"] for r in rows).items())),
            "exit_codes": {str(k): n for k, n in sorted(
                Counter(r.get("exit_code") for r in rows if "exit_code" in r).items())},
            "taken_off_again": sum(1 for r in rows if r.get("takeoffs", 0) > 1),
            "unsafe_runs": len(unsafe),
            "unsafe": dict(sorted(Counter(u for r in unsafe for u in r["unsafe"]).items()))}


def _fault_lines(doc: dict) -> list[str]:
    f = doc["faults"]
    kinds = ", ".join(f"{k} {n}" for k, n in f["injected"].items()) or "none"
    lines = ["## Faults", "",
             f"Injected: {kinds} (drawn after the flight had ended: "
             f"{sum(f['after_the_end'].values())}).", "",
             "Outcomes: " + ", ".join(f"{k} {n}" for k, n in f["reasons"].items())
             + "; exit codes: " + ", ".join(f"{k}: {n}" for k, n in f["exit_codes"].items())
             + f"; taken off more than once (in the take-off phase): {f['taken_off_again']}."
             , "",
             f"**Unsafe runs: {f['unsafe_runs']}**"
             + (" (" + ", ".join(f"{k}: {n}" for k, n in f["unsafe"].items()) + ")"
                if f["unsafe"] else "") + ".", ""]
    bad = [r for r in doc["runs"] if r.get("unsafe")]
    if bad:
        lines += ["| run | unsafe | reason | exit | faults (kind@t_s+length_s) |",
                  "|---|---|---|---|---|"]
        for r in bad:
            fs = " ".join(f"{x['kind']}@{x['t_s']:g}+{x['length_s']:g}" for x in r["faults"])
            lines.append(f"| {r['id']} | {', '.join(r['unsafe'])} | {r['reason']} | "
                         f"{r['exit_code']} | {fs} |")
        lines.append("")
    return lines


def json_text(doc: dict) -> str:
    return json.dumps(clean(doc), sort_keys=True, indent=1, allow_nan=False) + "\n"


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 1000 else f"{v:.0f}"
    return str(v)


def criteria_rows(doc: dict) -> list[list[str]]:
    """The criteria table's cells (markdown and rich alike)."""
    sets = doc["campaign"].get("sets") or []
    out = []
    for c in doc["criteria"]:
        worst = c["worst"]
        w = "-" if worst is None else f"{_fmt(worst['value'])} ({worst['run']})"
        label = "-" if c["set"] is None else sets[c["set"]]["label"]
        rate = "-" if c["pass_rate"] is None else f"{100 * c['pass_rate']:.0f} %"
        out.append([c["group"], label, c["metric"], c["threshold"] or "-", str(c["n"]), rate,
                    _fmt(c["mean"]), _fmt(c["p5"]), _fmt(c["p50"]), _fmt(c["p95"]), w])
    return out


HEADER = ["mission", "set", "criterion", "threshold", "n", "pass", "mean", "p5", "p50", "p95",
          "worst (run)"]


def markdown(doc: dict, pngs: Sequence[Path], plot_note: str | None) -> str:
    d = doc["campaign"]
    state = "complete" if doc["complete"] else (
        f"**incomplete** (interrupted: {doc['runs_done']} of {doc['runs_planned']} runs)")
    lines = ["# mocapnav campaign", "",
             f"{d['what']}, seeds {d['seeds']}: {doc['runs_done']} runs, {state}; "
             f"{doc['runs_passed']} passed every criterion"
             + (f" ({100 * doc['pass_rate']:.1f} %)." if doc["pass_rate"] is not None else "."),
             ""]
    if d.get("sets"):
        lines += ["Override sets: " + "; ".join(f"{i}: {s['label']}"
                                                for i, s in enumerate(d["sets"])) + ".", ""]
    lines += ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in criteria_rows(doc)]
    lines.append("")
    if doc["fired"]:
        lines += ["## Failsafes and checks that fired", "", "| reason | runs | times |",
                  "|---|---|---|"]
        lines += [f"| {k} | {v['runs']} | {v['times']} |" for k, v in doc["fired"].items()]
        lines.append("")
    if "faults" in doc:
        lines += _fault_lines(doc)
    bad = [r for r in doc["runs"] if not r["passed"]]
    lines += ["## Failing runs", ""]
    if not bad:
        lines += ["None.", ""]
    else:
        lines += ["Paths are in this campaign's folder, which the commands call DIR (a "
                  "campaign of one run, flown again, needs a folder of its own: NEW_DIR).", "",
                  "| run | reason | failed criteria | flight log | fly it again |",
                  "|---|---|---|---|---|"]
        for r in bad:
            failed = ", ".join(f"{c['metric']} {_fmt(c['measured'])}" for c in r["checks"]
                               if not c["passed"]) or (r.get("error") or "-")
            log = r.get("log") or "-"
            lines.append(f"| {r['id']} | {r['reason']} | {failed} | {log} | "
                         f"`{r.get('command', '')}` |")
        lines.append("")
    if pngs:
        lines += ["## Distributions", ""] + [f"![{p.stem}]({p.as_posix()})" for p in pngs] + [""]
    elif plot_note:
        lines += [plot_note, ""]
    return "\n".join(lines)


# The terminal's table: each mission (and override set) a heading row above its criteria,
# not columns of their own; then these columns left out, in this order, until it fits the
# width (campaign.md keeps them all); a criterion's words wrap.
TERMINAL_DROP = ("mean", "p5", "p95", "n", "threshold")
WRAPPED_CRITERION = 26   # a criterion wraps to this width before a column is left out
NUMERIC = ("n", "pass", "mean", "p5", "p50", "p95")


def terminal_columns(rows: Sequence[Sequence[str]], width: int) -> list[int]:
    """The indices of HEADER the terminal table shows at ``width`` columns: all but the
    mission and the set (heading rows) less TERMINAL_DROP's first ones until the cells fit:
    each column's widest cell or header (the criterion's at most WRAPPED_CRITERION) plus 2
    of padding, plus 2 for the table's edges."""
    keep = list(range(2, len(HEADER)))

    def need(cols: list[int]) -> int:
        total = 2
        for i in cols:
            w = max([len(HEADER[i]), *(len(r[i]) for r in rows)])
            total += 2 + (min(w, WRAPPED_CRITERION) if HEADER[i] == "criterion" else w)
        return total

    for name in TERMINAL_DROP:
        if need(keep) <= width:
            break
        keep.remove(HEADER.index(name))
    return keep


def _short_run(run: str, group: str) -> str:
    """A worst cell's run id without its mission's name, which heads its rows:
    "0.144 (double_square-s20)" -> "0.144 (s20)"."""
    return run.replace(f"({group}-", "(", 1)


def rich_table(doc: dict, width: int = 80):
    """The criteria table for a terminal of ``width`` columns: each mission, with its
    override set's number, a heading row; the columns that fit (terminal_columns), numbers
    never wrapped; a caption with the sets' labels and the columns left out."""
    from rich import box
    from rich.table import Table
    from rich.text import Text

    sets = [s["label"] for s in doc["campaign"].get("sets") or []]
    index = {label: i for i, label in enumerate(sets)}
    rows = [[*r[:-1], _short_run(r[-1], r[0])] for r in criteria_rows(doc)]
    cols = terminal_columns(rows, width)
    left_out = [h for i, h in enumerate(HEADER) if i > 1 and i not in cols]
    notes = [f"set {i}: {label}" for i, label in enumerate(sets)]
    if left_out:
        notes.append(f"left out at {width} columns: {', '.join(left_out)} "
                     f"(campaign.md has them)")
    t = Table(title="mocapnav campaign" + ("" if doc["complete"] else " (incomplete)"),
              box=box.SIMPLE_HEAD, caption="\n".join(notes) or None, caption_justify="left")
    for i in cols:
        h = HEADER[i]
        t.add_column(h, justify="right" if h in NUMERIC else "left",
                     overflow="fold", no_wrap=h in NUMERIC)
    heading = None
    for r in rows:
        here = r[0] if r[1] not in index else f"{r[0]}, set {index[r[1]]}"
        if here != heading:
            heading = here
            t.add_row(Text(here, style="bold"), *[""] * (len(cols) - 1))
        t.add_row(*[r[i] for i in cols])
    return t


def draw(doc: dict, out: Path) -> list[Path]:
    """One PNG per mission (or experiment): a histogram per numeric criterion, one colour per
    override set. [] without matplotlib."""
    from mocapnav.analysis import plots

    if not plots.available() or not doc["runs"]:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_group: dict[str, dict[str, dict[Any, list[float]]]] = {}
    for row in doc["runs"]:
        for metric, _, v, _ in _measures(row):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                continue
            by_group.setdefault(row["group"], {}).setdefault(metric, {}).setdefault(
                row.get("set"), []).append(float(v))
    sets = doc["campaign"].get("sets") or []
    paths = []
    (out / "plots").mkdir(parents=True, exist_ok=True)
    for group, metrics in by_group.items():
        n = len(metrics)
        cols = min(3, n)
        rows_ = math.ceil(n / cols)
        fig, axes = plt.subplots(rows_, cols, figsize=(4.2 * cols, 3.0 * rows_), squeeze=False)
        for ax, (metric, per_set) in zip(axes.flat, metrics.items()):
            for k, vals in per_set.items():
                label = None if k is None else sets[k]["label"]
                ax.hist(vals, bins=min(20, max(5, len(vals) // 3)), alpha=0.6, label=label)
            ax.set_title(metric, fontsize=9)
            ax.set_ylabel("runs", fontsize=8)
            if len(per_set) > 1:
                ax.legend(fontsize=6)
        for ax in list(axes.flat)[n:]:
            ax.axis("off")
        fig.suptitle(f"{group}: {doc['runs_done']} runs", fontsize=10)
        fig.tight_layout()
        safe = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in group)
        p = out / "plots" / f"{safe}.png"
        fig.savefig(p, dpi=90, metadata={"Software": None})
        plt.close(fig)
        paths.append(p.relative_to(out))
    return paths
