"""``ostlab experiment sensitivity``: which conclusions depend on which open choices (R1982-R1986).

The paper leaves open the sensor range, where the agents start, the movement metric, the sweep
pattern, the distribution of n_i and the GA's budget.  The study varies them *one at a time*
around the spec's defaults on a reduced design (R1982), runs every variation's tasks as one sweep
(identical tasks are computed once, R1922), and reports each claim's bootstrap verdict per
variation beside the baseline's (R1983).  A second part (R1984) searches a small grid of the
choices for a configuration matching both the paper's absolute times and Table 1's shape, and
reports the best as a *hypothesis with its fit*, never as a default.

>>> [v.name for v in VARIATIONS][:3]
['baseline', 'sensor_range=0', 'sensor_range=2']
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .methods import estimate_method_cost, get_unavailable
from .paper import (PAPER_AXIS_TOP, READINGS, Design, _csv, _md, analyse, build_tasks)
from .sweep import ResultStore, SweepReport, run_sweep

__all__ = ["Variation", "VARIATIONS", "SENSITIVITY", "SENSITIVITY_QUICK", "SEARCH_GRID", "build_study",
           "run_sensitivity", "FIT_AXIS_BAND"]

RESULTS_FORMAT = "ostlab-experiment-sensitivity/1"


@dataclass(frozen=True)
class Variation:
    """R1982: one change from the baseline: scenario options and/or the GA's budget."""

    name: str
    choice: str
    options: tuple[tuple[str, object], ...] = ()
    ga: tuple[tuple[str, int], ...] | None = None


#: R1982: the variations, one open choice at a time (the baseline is the spec's defaults).
VARIATIONS = (
    Variation("baseline", "-"),
    Variation("sensor_range=0", "sensor range", (("sensor_range", 0),)),
    Variation("sensor_range=2", "sensor range", (("sensor_range", 2),)),
    Variation("sensor_range=3", "sensor range", (("sensor_range", 3),)),
    Variation("base=centre", "base location", (("base", "centre"),)),
    Variation("base=subarea", "base location", (("base", "subarea"),)),
    Variation("moves=4", "movement metric", (("moves", 4),)),
    Variation("sweep=short", "sweep pattern", (("sweep", "short"),)),
    Variation("ndist=low", "n_i distribution", (("ndist", "low"),)),
    Variation("ndist=high", "n_i distribution", (("ndist", "high"),)),
    Variation("ga=20x25", "GA budget", ga=(("generations", 25), ("population", 20))),
    Variation("ga=80x200", "GA budget", ga=(("generations", 200), ("population", 80))),
)

#: R1982: the reduced design every variation runs (5 sets; ``--sets 10`` for the full study).
SENSITIVITY = Design(name="sensitivity", agents=(10, 30, 50), objects=(1, 20, 60, 200), sets=5, fig6_agents=10,
                     fig6_objects=(1, 20, 60), table_objects=(1, 20, 200), gap_instances=0,
                     methods=("C", "H", "G", "L"))
#: R1982: the design of ``--quick`` (tests and CI).
SENSITIVITY_QUICK = dataclasses.replace(SENSITIVITY, name="sensitivity-quick", agents=(10, 30), objects=(1, 10, 20),
                                        sets=3, fig6_objects=(1, 10), table_objects=(1, 20))

#: R1984: the grid of the hypothesis search (C only): sensor range x metric x base.
SEARCH_GRID = {"sensor_range": (0, 1, 2, 3), "moves": (8, 4), "base": ("corner", "centre", "subarea")}
#: R1984 (Choice: an axis top is above the largest value and, with ticks every 20,000 or 10,000,
#: less than one tick above it): our N = 10 makespan at M = 200 matches Fig. 5 when the axis top
#: over it is in this band.
FIT_AXIS_BAND = (1.0, 1.2)


def _search_design(base: Design) -> Design:
    return dataclasses.replace(base, name="search", methods=("C",), fig6_objects=())


def build_study(design: Design, variations=VARIATIONS, search: bool = True) -> list[tuple[str, Design]]:
    """R1982, R1984: (label, design) of every variation and of every point of the search grid."""
    out = []
    for v in variations:
        d = dataclasses.replace(design, name=v.name, options=v.options, ga=v.ga)
        if any(k == "moves" and val != 8 for k, val in v.options):
            d = dataclasses.replace(d, methods=tuple(m for m in d.methods if m != "G"))  # R1510: G is 8-connected
        out.append((v.name, d))
    if search:
        sd = _search_design(design)
        for r in SEARCH_GRID["sensor_range"]:
            for mv in SEARCH_GRID["moves"]:
                for b in SEARCH_GRID["base"]:
                    opts = (("base", b), ("moves", mv), ("sensor_range", r))
                    out.append((f"search:r={r},moves={mv},base={b}", dataclasses.replace(sd, options=opts)))
    return out


def _fit(design: Design, analysis: dict) -> dict:
    """R1984: how well a configuration matches the paper: Table 1 (both readings) and Fig. 5's axis."""
    table = {row["M"]: row for row in analysis["table1"]}
    fit = {}
    for name, reading in READINGS.items():
        logs = []
        for m, vals in reading.items():
            for n, pv in zip((20, 30, 40, 50), vals):
                o = table.get(m, {}).get(f"N={n}")
                if pv is not None and o is not None:
                    logs.append(np.log(o["value"] / pv))
        fit[f"table1_rms_{name}"] = round(float(np.sqrt(np.mean(np.square(logs)))), 4) if logs else None
        fit[f"table1_cells_{name}"] = len(logs)
    c10 = analysis["cells"].get(f"C/{design.agents[0]}/{max(design.objects)}")
    fit["C_max"] = c10["mean"] if c10 else None
    fit["axis_over_C_max"] = round(PAPER_AXIS_TOP["fig5"] / c10["mean"], 3) if c10 and max(design.objects) == 200 \
        else None
    return fit


def _summary(design: Design, analysis: dict) -> dict:
    claims = {c["id"]: {"verdict": c["verdict"], "probability": c["probability"],
                        "statistic": c["statistic"]} for c in analysis["claims"]}
    sp = {}
    for row in analysis["table1"]:
        for n in design.agents[1:]:
            if row.get(f"N={n}"):
                sp[f"{n}/{row['M']}"] = row[f"N={n}"]
    return {"claims": claims, "speedup": sp, "fit": _fit(design, analysis)}


def run_sensitivity(out_dir: str | os.PathLike, quick: bool = False, sets: int | None = None, jobs: int = 1,
                    scheduler: str | None = None, progress: bool | None = None, search: bool = True,
                    variations=VARIATIONS, design: Design | None = None, force: bool = False,
                    store: str | os.PathLike | None = None) -> tuple[SweepReport, dict]:
    """R1982-R1986: run (or resume) the study and write SENSITIVITY.md, sensitivity.csv and results.json."""
    design = design or (SENSITIVITY_QUICK if quick else SENSITIVITY)
    if sets is not None:
        design = dataclasses.replace(design, sets=sets)
    out = Path(out_dir)
    unavailable = get_unavailable()
    study = build_study(design, variations, search)
    per = [(label, d, build_tasks(d, unavailable)) for label, d in study]
    tasks = [t for _, _, ts in per for t in ts]
    report = run_sweep(tasks, ResultStore(Path(store) if store else out / "tasks"), jobs=jobs, scheduler=scheduler,
                       progress=progress, desc="experiment sensitivity", cost=estimate_method_cost)
    results, k = {}, 0
    for label, d, ts in per:
        rs = report.results[k:k + len(ts)]
        k += len(ts)
        results[label] = _summary(d, analyse(d, ts, rs, unavailable))
    doc = {"format": RESULTS_FORMAT, "design": dataclasses.asdict(design),
           "variations": [dataclasses.asdict(v) for v in variations], "search_grid": SEARCH_GRID if search else None,
           "fit_axis_band": FIT_AXIS_BAND, "results": results, "failures": len(report.failures)}
    _write_outputs(out, design, variations, doc, force)
    return report, doc


def _write_outputs(out: Path, design: Design, variations, doc: dict, force: bool) -> None:
    from ..outputs import write_output

    out.mkdir(parents=True, exist_ok=True)
    write_output(out / "results.json", json.dumps(doc, sort_keys=True, indent=1) + "\n", force=force)
    res = doc["results"]
    base = res.get("baseline")
    claim_ids = list(base["claims"]) if base else []
    rows = []
    for v in variations:
        r = res[v.name]
        row = {"variation": v.name, "choice": v.choice}
        for cid in claim_ids:
            c = r["claims"][cid]
            row[cid] = c["verdict"] + ("" if c["probability"] is None else f" (P={c['probability']})")
        for key in (f"{design.agents[-1]}/1", f"{design.agents[-1]}/20"):
            s = r["speedup"].get(key)
            row[f"speedup {key}"] = None if s is None else f"{s['value']} [{s['ci'][0]}, {s['ci'][1]}]"
        row.update({k: r["fit"][k] for k in ("table1_rms_A", "table1_rms_B", "axis_over_C_max")})
        rows.append(row)
    write_output(out / "sensitivity.csv", _csv(rows), force=force)
    search = sorted(((k, r) for k, r in res.items() if k.startswith("search:")),
                    key=lambda kv: (kv[1]["fit"]["table1_rms_B"] if kv[1]["fit"]["table1_rms_B"] is not None else 9,
                                    kv[0]))
    srows = [{"configuration": k[len("search:"):], **{f: r["fit"][f] for f in ("table1_rms_A", "table1_rms_B",
                                                                             "C_max", "axis_over_C_max")},
              **{f"speedup {key}": r["speedup"].get(key, {}).get("value") for key in
                 (f"{design.agents[-1]}/1", f"{design.agents[-1]}/20")}} for k, r in search]
    if srows:
        write_output(out / "search.csv", _csv(srows), force=force)
    write_output(out / "SENSITIVITY.md", _report(design, variations, doc, rows, srows, claim_ids), force=force)


def _report(design: Design, variations, doc: dict, rows: list[dict], srows: list[dict], claim_ids) -> str:
    L = []
    add = L.append
    res = doc["results"]
    add(f"# Sensitivity of the paper's conclusions to the choices it leaves open ({design.name})\n")
    add("Generated by `ostlab experiment sensitivity`" + (" --quick" if "quick" in design.name else "") + ". "
        f"Design: N = {', '.join(map(str, design.agents))}; M = {', '.join(map(str, design.objects))}; "
        f"{design.sets} sets per M (seeds 1000 M + k, the paper experiment's); methods "
        f"{', '.join(design.methods)}; Fig. 6 at N = {design.fig6_agents}, M = "
        f"{', '.join(map(str, design.fig6_objects))}. Each variation changes one choice from the spec's "
        "defaults; verdicts are the paper experiment's bootstrap verdicts (R1973) with P = the share of "
        "replicates in which the claim holds.\n")
    add("## Verdicts per variation\n")
    add(_md(rows))
    add("## Which conclusions depend on which choices\n")
    base = res["baseline"]["claims"]
    for cid in claim_ids:
        changed = [f"{v.name} ({res[v.name]['claims'][cid]['verdict']})" for v in variations
                   if v.name != "baseline" and res[v.name]["claims"][cid]["verdict"] != base[cid]["verdict"]]
        add(f"- **{cid}** (baseline: {base[cid]['verdict']}): " + (
            "changes under " + ", ".join(changed) if changed else "the same verdict under every variation") + ".")
    add("\nG's decoder (R1510) is 8-connected only, so under moves=4 the claim comparing C with G is not tested.\n")
    if srows:
        add("## Searching for a configuration that matches the paper (R1984)\n")
        lo, hi = doc["fit_axis_band"]
        add(f"C only, on a grid of sensor range x metric x base ({len(srows)} configurations). Table 1's fit is the "
            f"RMS of log(ours / paper) over the {res[next(iter(res))]['fit']['table1_cells_B']} cells both have "
            f"(rows M = {', '.join(map(str, design.table_objects))}), for each reading; the absolute fit is the paper's "
            f"Fig. 5 axis top (120,000) over our N = {design.agents[0]} makespan at M = {max(design.objects)}, "
            f"which matches when it lies in [{lo}, {hi}] (a Choice, R1984). Best Table 1 fit (reading B) first:\n")
        add(_md(srows[:12]))
        both = [r for r in srows if r["axis_over_C_max"] is not None and lo <= r["axis_over_C_max"] <= hi]
        measured = any(r["axis_over_C_max"] is not None for r in srows)
        best = srows[0]
        add(f"**Hypothesis (not a default):** the best Table 1 fit is `{best['configuration']}` with RMS log ratio "
            f"{best['table1_rms_B']} (reading B) / {best['table1_rms_A']} (reading A) and an axis ratio of "
            f"{best['axis_over_C_max']} (1.0-1.2 would match Fig. 5). "
            + (f"Configurations matching the absolute times as well: {', '.join(r['configuration'] for r in both)}."
               if both else "This design has no M = 200, so the absolute times are not compared." if not measured
               else "No configuration of the grid matches the paper's absolute times: the axis ratios range "
               f"from {min(r['axis_over_C_max'] for r in srows if r['axis_over_C_max'] is not None)} to "
               f"{max(r['axis_over_C_max'] for r in srows if r['axis_over_C_max'] is not None)}, so the "
               "remaining factor lies outside these choices (a different time unit or a different cost per "
               "object).")
            + (f" Counted in a unit of one third of our step (one unit per module action, hypothesis (1) of "
               f"REPORT.md), the best fit's axis ratio would be {best['axis_over_C_max'] / 3:.3f}."
               if best["axis_over_C_max"] is not None else "") + " None of these "
            "choices is made the default: the paper's text supports none of them over the spec's reasons.\n")
    return "\n".join(L).rstrip() + "\n"
