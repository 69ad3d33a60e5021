"""The gallery ``index.html``: one card per thesis figure in thesis order, then the tables.

Static HTML with relative links (opens from disk, no server). Everything on it comes from
the registries and the results folder: the figure specs (which traces feed a figure), the
PNG/PDF files ``empc report`` wrote, the claim ledger ``claims.json`` ``empc check --json``
wrote, the config hash stored in each trace and the tables in ``tables/``. A thesis figure
with no PNG (not registered, or its traces not run) gets a "not produced" card, so the
number of missing figures is visible. A small inline script counts the images that loaded
and writes the count into the page (``#img-status``), for a headless-browser check.
"""

from __future__ import annotations

import html
import os
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd

from empc_cli import __version__
from empc_cli.claims.ledger import CLAIMS_FILE, read_claims
from empc_cli.core.trace import stored_config_sha256
from empc_cli.report import FigureSpec, figure_specs
from empc_cli.report.auv import CONTROLLERS
from empc_cli.runs import trace_path
from empc_cli.runs.auv import FIGURES as AUV_FIGURES
from empc_cli.runs.sweep import figure_rows, figure_table

# Figures per thesis chapter (FIGURES.md; tests/test_report_catalogue.py checks the count).
CHAPTER_FIGURES = {1: 1, 2: 1, 3: 35, 4: 18, 5: 7}
THESIS_FIGURES = tuple(
    f"fig{chapter}_{n:02d}"
    for chapter, count in CHAPTER_FIGURES.items()
    for n in range(1, count + 1)
)
THESIS_TABLES = ("table3_1", "table5_3")

CAPTIONS = {
    "fig1_01": "The parts of an MPC loop: an optimiser that uses a model, a cost function with "
    "constraints and the reference; a state estimator feeding it the state; a plant hit by "
    "a disturbance.",
    "fig2_01": "The receding horizon on a real run: at time k the MPC predicts the output over "
    "Np steps along a reference trajectory that approaches the set-point, applies only the "
    "first planned move, and plans again at k + 1 from the new measurement.",
    "fig3_01": "The AUV in the earth-fixed frame OXZ and its body-fixed frame Cxz, pitched by "
    "theta_c; surge u along its axis, heave w across it.",
    "fig3_34": "Condition number of the QP Hessian over time, C3 (constant input weight) vs C4 "
    "(state-dependent weight), 100 m offset: the state-dependent weight keeps it much lower.",
    "fig3_35": "The same comparison of Hessian condition numbers at 20 m offset.",
    "fig4_01": "FIR plant regulated to zero by PE-MPC: input and output. The input is shaped "
    "by the persistent-excitation constraint, never by its bounds.",
    "fig4_02": "Regulation: RLS estimates of the three FIR coefficients against the true values.",
    "fig4_03": "Regulation: magnitude spectrum of the input; three peaks mean excitation of "
    "order three.",
    "fig4_04": "Set-point changes at k = 75 and 200 and a plant change at k = 125: the output "
    "follows the set-point with a small oscillation.",
    "fig4_05": "Set-point run: RLS estimates converge before and after the plant change, "
    "faster after the covariance reset.",
    "fig4_06": "Set-point run: input spectrum, rich enough to identify the model.",
    "fig4_07": "A short interval of the set-point run: input bounds, the two PE roots and the "
    "chosen input per step; the input never lies in the excluded interval.",
    "fig4_08": "Base case (rho_0 = 2.5, P = 3, plant change at k = 55): input and output.",
    "fig4_09": "Base case: the parameter estimates converge.",
    "fig4_10": "Longer PE period P = 5: the input changes shape.",
    "fig4_11": "P = 5: the estimates converge more slowly than in the base case.",
    "fig4_12": "Lower excitation level rho_0 = 1.8: input of similar shape, but smaller.",
    "fig4_13": "rho_0 = 1.8: the estimates converge more slowly than in the base case.",
    "fig4_14": "State-space plant, full state feedback: the output tracks the set-point "
    "(change at k = 200) and the ARMA estimates converge to a = 1, b = 0.5.",
    "fig4_15": "Same run: one QP per step (PE inactive) on the approach, two QPs near the "
    "set-point (PE active); which QP was solved at each step.",
    "fig4_16": "Kalman filter in the loop, sinusoidal set-point from k = 200: PE-MPC moves the "
    "plant away from rest to excite it; the estimates converge.",
    "fig4_17": "Same run: after k = 200 both PE constraints are inactive.",
    "fig4_18": "Same run: input and output spectra with two peaks each; the Kalman estimate "
    "follows the state.",
    "fig5_01": "The bubble-column photobioreactor: light, air and CO2 supply, feed and outflow, "
    "the TIC measurement and the offline cell counts.",
    "fig5_02": "Simulated batch culture: the UKF biomass estimate converges to the true value "
    "and the filtered TIC rejects the measurement noise.",
    "fig5_03": "Continuous mode: dilution input and TIC measurements (a synthetic surrogate of "
    "the laboratory data, which is not available).",
    "fig5_04": "Biomass estimated by the EKF, the UKF and the UKF that also estimates mu_max, "
    "against the offline counts; and their estimation errors.",
    "fig5_05": "The mu_max estimate with its covariance, against the identified value.",
    "fig5_06": "Weakly unobservable system under NMPC with an EKF: once the estimate reaches 0 "
    "the gain vanishes, the control stops and the state drifts.",
    "fig5_07": "The same system with a UKF: the estimate tracks the state and NMPC regulates "
    "it near 0.",
    "figS5_2": "Supplementary (beyond the thesis): the section 5.4 loop with an EKF, a UKF and "
    "a bootstrap particle filter on the same plant noise; state, error, gain, filter step time.",
    "figS5_3": "Supplementary (beyond the thesis): the photobioreactor with a bootstrap particle "
    "filter without and with mu_max estimation against the two UKFs; biomass and mu_max.",
    "figS3_1": "Supplementary: AUV offset sweep (C1-C7 x 10-150 m x altimeter-noise seeds, "
    "metrics only): probability of reaching the floor from each initial offset, with its "
    "Wilson 95 % interval.",
}
for _case, _ids in AUV_FIGURES.items():  # Figs 3.2-3.33: one pair per thesis case
    _ctl, _offset = _case.split("-offset")
    _what = f"{_ctl} ({CONTROLLERS[_ctl]}), {_offset} m above the target altitude"
    CAPTIONS.setdefault(_ids[0], f"{_what}: true state and EKF estimate.")
    CAPTIONS.setdefault(
        _ids[1], f"{_what}: rudder input and measured altitude; path in the earth frame."
    )

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
.grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(420px, 1fr)); gap: 1em; }
.card { border: 1px solid #ccc; border-radius: 6px; padding: 0.7em; background: #fff; }
.card.missing { background: #f6f6f6; color: #777; }
.card img { width: 100%; height: auto; }
.card h3 { margin: 0 0 0.3em 0; }
.verdict { font-weight: bold; padding: 0 0.3em; border-radius: 3px; }
.PASS { background: #d4edda; } .FAIL { background: #f8d7da; } .FINDING { background: #fff3cd; }
table { border-collapse: collapse; font-size: 0.85em; }
td, th { border: 1px solid #ddd; padding: 2px 5px; text-align: left; vertical-align: top; }
.small { font-size: 0.8em; color: #555; }
"""

SCRIPT = """
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const ok = imgs.filter((i) => i.complete && i.naturalWidth > 0).length;
  const el = document.getElementById("img-status");
  el.dataset.loaded = ok; el.dataset.total = imgs.length;
  el.textContent = ok + " of " + imgs.length + " images loaded";
});
"""


def order_key(item_id: str) -> tuple[int, int, int]:
    """Thesis order: fig1_01, fig2_01, fig3_01 ... fig5_07, then the supplementary figS*."""
    match = re.fullmatch(r"(?:fig|table)(S?)(\d+)_(\d+)", item_id)
    if not match:
        return (2, 0, 0)
    supplementary, chapter, number = match.groups()
    return (int(bool(supplementary)), int(chapter), int(number))


def _number(fig_id: str) -> str:
    chapter, number = fig_id.removeprefix("fig").split("_")
    return f"{chapter}.{int(number)}"


def _caption(fig_id: str, spec: FigureSpec | None) -> str:
    if fig_id in CAPTIONS:
        return CAPTIONS[fig_id]
    draw = getattr(spec.draw, "func", spec.draw) if spec else None
    doc = (draw.__doc__ or "").strip().splitlines() if draw else []
    return doc[0] if doc else ""


def _href(target: Path, out: Path) -> str:
    """Relative link from the gallery folder, HTML-escaped."""
    return html.escape(Path(os.path.relpath(target, out)).as_posix())


def _link(target: Path, out: Path, text: str) -> str:
    return f'<a href="{_href(target, out)}">{html.escape(text)}</a>'


def _sources(spec: FigureSpec | None, results: Path, out: Path) -> str:
    """Trace files (with the config hash stored in each) a figure is drawn from."""
    if spec is None:
        return "not registered in figure_specs()"
    if spec.source is not None:
        return "robustness rows in " + _link(spec.source(results), out, spec.source(results).name)
    if spec.table:
        path = figure_table(results, spec.fig_id)
        rows = figure_rows(results, spec.fig_id)
        if rows is None:
            return f"sweep table {html.escape(str(path))} (not complete yet: 'empc run all')"
        failed = int((rows["status"] != "ok").sum())
        return f"{len(rows)} runs ({failed} failed), one row each, in " + _link(
            path, out, path.name
        )
    if not spec.cases:
        return "drawing (no trace)"
    items = []
    for case in spec.cases:
        path = trace_path(results, spec.experiment, case)
        sha = stored_config_sha256(path) if path.exists() else None
        what = f"config {sha[:12]}" if sha else "not run"
        items.append(f"{_link(path, out, path.name)} <span class='small'>({what})</span>")
    return ", ".join(items)


def _claims_html(claims: list[dict[str, Any]]) -> str:
    if not claims:
        return ""
    rows = []
    for c in claims:
        rule = html.escape(c["threshold"])
        if c.get("min_fraction") is not None:
            rule += f" in &ge; {c['min_fraction']:.0%} of seeds"
        rows.append(
            f"<tr><td><span class='verdict {c['verdict']}'>{c['verdict']}</span></td>"
            f"<td>{html.escape(c['statement'])}<br><span class='small'>{html.escape(c['id'])}: "
            f"{html.escape(c['statistic'])}</span></td>"
            f"<td>{html.escape(str(c['measured']))}{_robust_html(c)}</td><td>{rule}</td></tr>"
        )
    head = "<tr><th>verdict</th><th>claim</th><th>measured</th><th>threshold</th></tr>"
    return f"<table>{head}{''.join(rows)}</table>"


def _robust_html(claim: dict[str, Any]) -> str:
    """The claim's robustness label and share (``empc robustness``), when the ledger has it."""
    robust = claim.get("robustness")
    if not robust:
        return ""
    return (
        f"<br><span class='small'>over {robust['sets']} parameter sets: {robust['label']} "
        f"(thesis holds on {robust['share']:.0%})</span>"
    )


def _card(
    fig_id: str, spec: FigureSpec | None, claims: list[dict[str, Any]], results: Path, out: Path
) -> str:
    png, pdf = out / "figures" / f"{fig_id}.png", out / "figures" / f"{fig_id}.pdf"
    title = (
        f"Figure {_number(fig_id)}"
        if not fig_id.startswith("figS")
        else f"Supplementary {fig_id[3:]}"
    )
    head = f"<h3 id='{fig_id}'>{title} <span class='small'>{fig_id}</span></h3>"
    caption = f"<p>{html.escape(_caption(fig_id, spec))}</p>"
    if png.exists():
        target = _href(pdf if pdf.exists() else png, out)
        body = f"<a href='{target}'><img src='{_href(png, out)}' alt='{fig_id}'></a>"
        status, css = "", "card"
    else:
        body, status, css = "", "<p><b>not produced</b></p>", "card missing"
    sources = f"<p class='small'>from: {_sources(spec, results, out)}</p>"
    return f"<div class='{css}'>{head}{caption}{status}{body}{_claims_html(claims)}{sources}</div>"


def _table_html(table_id: str, claims: list[dict[str, Any]], out: Path) -> str:
    folder = out / "tables"
    csv, md = folder / f"{table_id}.csv", folder / f"{table_id}.md"
    head = f"<h3 id='{table_id}'>{table_id}</h3>"
    if not csv.exists():
        return f"<div class='card missing'>{head}<p><b>not produced</b></p></div>"
    text = md.read_text() if md.exists() else ""
    note = text.split("\n\n", 1)[0] if text and not text.startswith("|") else ""
    frame = pd.read_csv(csv)
    table = frame.to_html(index=False, float_format=lambda v: f"{v:.4g}", na_rep="-", border=0)
    links = " | ".join(
        _link(folder / f"{table_id}.{ext}", out, ext.upper())
        for ext in ("csv", "md", "tex")
        if (folder / f"{table_id}.{ext}").exists()
    )
    return (
        f"<div class='card'>{head}<p>{html.escape(note)}</p>{table}"
        f"<p class='small'>{links}</p>{_claims_html(claims)}</div>"
    )


def write_gallery(results: Path, out: Path) -> Path:
    """Write ``<out>/index.html`` from the figure specs, ``<out>/figures`` and the ledger."""
    specs = figure_specs()
    claims = read_claims(results / CLAIMS_FILE)
    by_figure: dict[str, list[dict[str, Any]]] = {}
    for claim in claims:
        for fig_id in claim["figures"]:
            by_figure.setdefault(fig_id, []).append(claim)
    ids = sorted(set(THESIS_FIGURES) | set(specs), key=order_key)
    cards = [_card(i, specs.get(i), by_figure.get(i, []), results, out) for i in ids]
    missing = [i for i in THESIS_FIGURES if not (out / "figures" / f"{i}.png").exists()]
    tables = sorted(
        set(THESIS_TABLES) | {p.stem for p in (out / "tables").glob("*.csv")}, key=order_key
    )
    verdicts = [c["verdict"] for c in claims]
    ledger = (
        f"claims: {verdicts.count('PASS')} pass, {verdicts.count('FAIL')} fail, "
        f"{verdicts.count('FINDING')} findings (thesis claims that do not reproduce on our "
        f"models) of {len(claims)}, from {_link(results / CLAIMS_FILE, out, CLAIMS_FILE)}"
        if claims
        else "claims: no ledger yet (empc check --json writes claims.json)"
    )
    produced = len(THESIS_FIGURES) - len(missing)
    summary = (
        f"<p>Thesis figures produced: <b>{produced} of {len(THESIS_FIGURES)}</b>"
        + (f" (not produced: {', '.join(missing)})" if missing else "")
        + f". {ledger}. <span id='img-status'>images not checked</span></p>"
    )
    stamp = datetime.now(UTC).isoformat(timespec="seconds")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>empc: Marafioti (NTNU 2010) reproduced</title><style>{STYLE}</style></head>
<body>
<h1>Enhanced MPC (Marafioti, NTNU 2010): every figure, reproduced from closed-loop runs</h1>
{summary}
<p class="small">empc {__version__}, written {stamp}. Figures are drawn from the HDF5 traces
listed on each card (Figs 1.1, 3.1 and 5.1 are drawings); claims are statistics of those
traces with stated thresholds. FINDING = the thesis claim does not reproduce here (reported,
expected). Click a figure for its PDF.</p>
<div class="grid">
{chr(10).join(cards)}
</div>
<h2>Tables</h2>
<div class="grid">
{chr(10).join(_table_html(t, by_figure.get(t, []), out) for t in tables)}
</div>
<script>{SCRIPT}</script>
</body></html>
"""
    path = out / "index.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page, encoding="utf-8")
    return path
