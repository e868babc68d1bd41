"""The paper reproduction's tables (text and markdown) and the paper's claims, checked."""
from __future__ import annotations

import math
from typing import List, Optional, Sequence

import numpy as np

from . import scenarios as sc
from .paper_run import (FlightSummary, PAPER_COLUMNS, PAPER_COLUMN_OF, PAPER_TABLES, PaperRun,
                        ROWS, SHORT)




# ---- tables ------------------------------------------------------------------------------------

def _metric(rms: dict, row: str, against: str) -> float:
    return rms[row] if row in ("x", "y", "z") else rms[f"{row}_{against}"]


def _fmt(v: float, width: int = 8) -> str:
    if v is None:
        return " " * width
    if not math.isfinite(v):
        return f"{'div.':>{width}s}"
    return f"{v:{width}.4f}" if v < 10 else f"{v:{width}.1f}"


def table_rows(run_: PaperRun, scn: sc.Scenario) -> List[dict]:
    """Rows of one scenario's table: metric, against, sim values per controller, paper values."""
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    rows = []
    for against in ("cmd", "zero"):
        for row in ROWS:
            if against == "zero" and row in ("x", "y", "z"):
                continue
            sim = [_metric(f.rms, row, against) for f in flights]
            pap = list(paper[row]) if paper and (row in ("x", "y", "z") or against == "zero") \
                else None
            name = row if row in ("x", "y", "z") else f"{row} vs {'cmd' if against == 'cmd' else '0'}"
            rows.append({"metric": name, "row": row, "against": against, "sim": sim,
                         "paper": pap})
    return rows


def format_table(run_: PaperRun, scn: sc.Scenario) -> str:
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    cols = [SHORT.get(f.controller, f.controller[:8]) for f in flights]
    head = f"{'RMS [m, rad]':<14s}" + "".join(f"{c:>9s}" for c in cols)
    if paper:
        head += "  ||" + "".join(f"{c.replace('eps ', ''):>9s}" for c in PAPER_COLUMNS)
    lines = [f"== {scn.name}: {scn.title}"]
    if paper:
        lines.append(f"   beside it (after ||): the paper's {paper['title']}")
    lines += [head, "-" * len(head)]
    for r in table_rows(run_, scn):
        line = f"{r['metric']:<14s}" + "".join(f" {_fmt(v)}" for v in r["sim"])
        if paper:
            line += "  ||" + ("".join(f" {_fmt(v)}" for v in r["paper"]) if r["paper"] else "")
        lines.append(line)
    legend = ", ".join(f"{SHORT.get(f.controller, f.controller)} = {f.label}" for f in flights)
    lines.append(f"   {legend}; whole flight of {flights[0].duration_s:g} s, seed "
                 f"{flights[0].seed}" if flights else "")
    return "\n".join(lines)


def format_noise_table(run_: PaperRun) -> str:
    """The noise sweep: one block per level, position RMS [m] per controller."""
    group = [s for s in run_.scenarios if s.group == "noise"]
    if not group:
        return ""
    base = next((s for s in run_.scenarios if s.name == "sinusoid"), None)
    levels = ([base] if base else []) + group
    ctrls = group[0].controllers
    head = f"{'noise level':<22s}{'':4s}" + "".join(
        f"{SHORT.get(c.name, c.name[:8]):>9s}" for c in ctrls)
    lines = ["== noise sweep: lemniscate with the sinusoidal disturbance, position RMS [m] and "
             "phi vs cmd [rad]", head, "-" * len(head)]
    for s in levels:
        label = "none" if s is base else s.name.replace("noise_", "")
        for row, against in (("x", ""), ("y", ""), ("z", ""), ("phi", "cmd")):
            vals = []
            for c in ctrls:
                f = run_.get(s.name, c.name)
                vals.append(_metric(f.rms, row, against or "cmd") if f else float("nan"))
            name = label if row == "x" else ""
            metric = row if row != "phi" else "phi cmd"
            lines.append(f"{name:<22s}{metric:<8s}" + "".join(f" {_fmt(v)}" for v in vals))
    lines.append("   paper levels: 'noise power' P read as variance on every measured state "
                 "(sigma = sqrt(P)); crazyflie: 1 mm, 7 mm/s, 4 mrad, 4 mrad/s; div. = left "
                 "1 km (crashed)")
    return "\n".join(lines)


def markdown_table(run_: PaperRun, scn: sc.Scenario) -> str:
    flights = run_.of(scn)
    paper = PAPER_TABLES.get(scn.paper_table)
    cols = [f.label.replace(" (Ref. [10] stand-in)", "*") for f in flights]
    head = ["RMS"] + cols + ([f"paper {c}" for c in PAPER_COLUMNS] if paper else [])
    out = [f"**{scn.name}**: {scn.title}" + (f" (beside: the paper's {paper['title']})"
                                               if paper else ""), "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table_rows(run_, scn):
        cells = [r["metric"]] + [_fmt(v, 0).strip() for v in r["sim"]]
        if paper:
            cells += ([f"{v:.3f}" for v in r["paper"]] if r["paper"] else [""] * 5)
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


def markdown_side_by_side(run_: PaperRun, names: Sequence[str]) -> str:
    """One compact table for the variants of a lab scenario (e.g. lab and ideal sensing):
    each cell "simulated (paper)", the paper's five columns, angles against zero as the
    paper's targets are zero."""
    scns = [s for s in run_.scenarios if s.name in names]
    if not scns or not scns[0].paper_table:
        return ""
    paper = PAPER_TABLES[scns[0].paper_table]
    head = ["RMS [m, rad]"] + [f"{c}: sim (paper)" for c in
                               ("HGDO eps 0.01", "HGDO eps 0.04", "HGDO eps 0.08",
                                "ESO* (Ref. [10])", "SMC only")]
    out = [f"**{paper['title'].replace(', hardware', '')}**: simulated beside the paper's "
           f"hardware values", ""]
    for scn in scns:
        sensing = "lab sensing" if scn.noise is not None else "ideal sensing"
        out += [f"*{scn.name}* ({sensing})", "", "| " + " | ".join(head) + " |",
                "|" + "---|" * len(head)]
        for row in ROWS:
            cells = [row if row in ("x", "y", "z") else f"{row} vs 0"]
            for key, col in PAPER_COLUMN_OF.items():
                fs = run_.get(scn.name, key)
                v = float("nan") if fs is None else _metric(fs.rms, row, "zero")
                cells.append(f"{_fmt(v, 0).strip()} ({paper[row][col]:.3f})")
            out.append("| " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out).rstrip()


def markdown_noise_table(run_: PaperRun) -> str:
    group = [s for s in run_.scenarios if s.group == "noise"]
    if not group:
        return ""
    base = next((s for s in run_.scenarios if s.name == "sinusoid"), None)
    ctrls = group[0].controllers
    head = ["noise", "RMS"] + [c.label.replace(" (Ref. [10] stand-in)", "*") for c in ctrls]
    out = ["**noise sweep**: lemniscate, sinusoidal disturbance", "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in ([base] if base else []) + group:
        label = "none" if s is base else s.name.replace("noise_", "")
        for row in ("x", "y", "z", "phi"):
            vals = []
            for c in ctrls:
                f = run_.get(s.name, c.name)
                vals.append(_fmt(_metric(f.rms, row, "cmd"), 0).strip() if f else "")
            out.append("| " + " | ".join([label if row == "x" else "",
                                          row if row != "phi" else "phi vs cmd"] + vals) + " |")
    return "\n".join(out)


# ---- the paper's claims, checked -----------------------------------------------------------

def _pos(fs: Optional[FlightSummary]) -> Optional[np.ndarray]:
    return None if fs is None else np.array([fs.rms["x"], fs.rms["y"], fs.rms["z"]])


def _norm3(fs: FlightSummary) -> float:
    """3D position RMS, sqrt(mean |x_d - x|^2) [m] (inf for a crashed flight)."""
    v = float(np.sqrt(np.sum(_pos(fs) ** 2)))
    return v if math.isfinite(v) else float("inf")


def claims(run_: PaperRun) -> List[dict]:
    """The paper's claims that simulation can test, each with a verdict and the numbers."""
    out = []
    g = run_.get

    def add(cid, claim, source, holds, evidence):
        out.append({"id": cid, "claim": claim, "source": source,
                    "verdict": "holds" if holds else "does not hold", "evidence": evidence})

    def fmt3(v):
        return "[" + ", ".join(f"{1e3 * x:.1f}" for x in v) + "] mm"

    for name in ("sinusoid", "dryden"):
        fl = [g(name, c) for c in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08", "smc")]
        if all(fl) and not any(f.diverged for f in fl):
            p = [_pos(f) for f in fl]
            ok = all(np.all(p[i] <= p[i + 1] * (1 + 1e-9)) for i in range(2)) and \
                np.all(p[2] < p[3])
            add(f"order_{name}", "position RMS ordered eps 0.01 <= 0.04 <= 0.08 < SMC only "
                "(no noise)", f"SPEC 9, simulation section ({name})", ok,
                "; ".join(f"{lab} {fmt3(v)}" for lab, v in
                          zip(("0.01", "0.04", "0.08", "SMC"), p)))
            est = [fl[i].estimation["d1_after"][0] for i in range(3)]
            add(f"estimate_{name}", "the smaller eps, the better the disturbance estimate",
                f"Fig. SimSin/SimDryden ({name})", est[0] <= est[1] <= est[2],
                "RMS(dhat1_x - d1_x) after the transient: " +
                ", ".join(f"eps {e}: {v:.4f} m/s^2" for e, v in zip((0.01, 0.04, 0.08), est)))
    a, b = g("sinusoid", "ude"), g("sinusoid", "hgdo_0.01")
    if a and b:
        diff = max(abs(a.rms[k] - b.rms[k]) for k in a.rms)
        add("ude_equals_hgdo", "UDE (consistent start, tau = eps) equals the HGDO",
            "SPEC 3/8", diff < 1e-6, f"largest RMS difference {diff:.2e}")
    a, b, c = g("sinusoid", "ude_paper"), g("sinusoid", "hgdo_0.01"), g("sinusoid", "ude")
    if a and b and c:
        pa, pb = a.estimation["d1_peak_first_1s"], b.estimation["d1_peak_first_1s"]
        after = abs(a.estimation["d1_after"][0] - c.estimation["d1_after"][0])
        add("ude_overshoot", "UDE shows a large overshoot at the start; after it, its accuracy "
            "equals the HGDO with eps = 0.01", "simulation section, Fig. SimSin",
            pa > 3 * pb and after < 1e-4,
            f"peak |dhat1| in the first second: UDE paper start {pa:.2f}, HGDO {pb:.2f} m/s^2 "
            f"(from the start value x(0)/tau, not from the estimator: started consistently "
            f"the UDE is the HGDO); estimate error after {a.after_s:g} s differs by {after:.1e}")
    a, b = g("sinusoid", "hgdo_0.08"), g("sinusoid", "eso")
    if a and b:
        ea, eb = a.estimation["d1_first_1s"][0], b.estimation["d1_first_1s"][0]
        add("faster_than_ref10", "even with eps = 0.08 the HGDO converges faster than Ref. "
            "[10]", "simulation section", ea < eb,
            f"RMS estimate error in the first second: HGDO eps 0.08 {ea:.4f}, ESO stand-in "
            f"{eb:.4f} m/s^2 (the stand-in is not Ref. [10]'s observer)")
    fl = {(lvl, k): g(lvl, k) for lvl in ("noise_crazyflie", "noise_paper_0.001")
          for k in ("hgdo_0.01", "smc")}
    if all(fl.values()):
        n3 = {key: _norm3(f) for key, f in fl.items()}
        add("noise_paper_levels", "with the paper's noise levels the eps = 0.01 estimates stay "
            "reasonable and the tracking better than the benchmarks", "Fig. noise",
            n3[("noise_paper_0.001", "hgdo_0.01")] <= n3[("noise_paper_0.001", "smc")],
            f"lowest paper level, 0.001 W read as variance (sigma 32 mm, 32 mm/s, 32 mrad, "
            f"32 mrad/s): 3D position RMS HGDO eps 0.01 "
            f"{1e3 * n3[('noise_paper_0.001', 'hgdo_0.01')]:.0f} mm, SMC only "
            f"{1e3 * n3[('noise_paper_0.001', 'smc')]:.0f} mm")
        add("noise_realistic", "with realistic Crazyflie noise the HGDO (eps = 0.01) still "
            "beats SMC only", "Fig. noise, realistic levels (ours)",
            n3[("noise_crazyflie", "hgdo_0.01")] < n3[("noise_crazyflie", "smc")],
            f"1 mm, 7 mm/s, 4 mrad, 4 mrad/s: 3D position RMS HGDO eps 0.01 "
            f"{1e3 * n3[('noise_crazyflie', 'hgdo_0.01')]:.1f} mm, SMC only "
            f"{1e3 * n3[('noise_crazyflie', 'smc')]:.1f} mm")
    for scn in (s for s in run_.scenarios if s.paper_table):
        name = scn.name
        fl = {k: g(name, k) for k in PAPER_COLUMN_OF}
        if not all(fl.values()):
            continue
        n3 = {k: _norm3(f) for k, f in fl.items()}
        sensing = "lab sensing" if scn.noise is not None else "ideal sensing"
        table = f"Table {scn.paper_table} ({name}, {sensing})"
        listing = "; ".join(f"{SHORT[k]} {1e3 * v:.1f}" for k, v in n3.items())
        add(f"smc_worst_{name}", "SMC only has the largest position error", table,
            all(n3["smc"] >= v for v in n3.values()), f"3D position RMS [mm]: {listing}")
        add(f"eps001_best_{name}", "HGDO with eps = 0.01 has the smallest position error of "
            "the HGDOs and SMC", table,
            all(n3["hgdo_0.01"] <= n3[k] * (1 + 1e-9) for k in n3 if k != "eso"),
            f"3D position RMS [mm]: {listing}")
        add(f"beats_ref10_{name}", "every HGDO, even eps = 0.08, beats Ref. [10]", table,
            all(n3[k] < n3["eso"] for k in ("hgdo_0.01", "hgdo_0.04", "hgdo_0.08")),
            f"3D position RMS [mm]: {listing} (ESO* is a stand-in, not Ref. [10])")
    return out


def format_claims(items: List[dict]) -> str:
    lines = ["== the paper's claims in simulation"]
    for c in items:
        lines.append(f"[{c['verdict']:>13s}] {c['claim']} ({c['source']})")
        lines.append(f"{'':16s}{c['evidence']}")
    return "\n".join(lines)
