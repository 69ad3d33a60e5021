"""The chapter's thesis figures on the most thesis-like parameter set of a robustness study
(``empc robustness EXPERIMENT --thesis-like``): reruns, figures and their page."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def thesis_like_folder(results: Path, name: str) -> Path:
    return results / "thesis-like" / name.replace("-", "_")


def draw_thesis_like(results: Path, name: str, engine: Any, progress: Any) -> Path:
    """Rerun the cases of the experiment's thesis figures on its most thesis-like set
    (traces under ``<results>/thesis-like/<experiment>/``), draw those figures there with the
    default drawing code, and write the section ``README.md`` beside them: the set against
    the spec, and each figure with its caption. The default figures are not touched."""
    from empc_cli.core.config import resolve
    from empc_cli.core.engine import run_jobs
    from empc_cli.core.robustness import thesis_like, thesis_like_config
    from empc_cli.core.runner import Job, experiment, trace_path
    from empc_cli.errors import EmpcError
    from empc_cli.report.catalogue import draw_figures, figure_specs
    from empc_cli.report.records import CAPTIONS
    from empc_cli.report.robustness import markdown_table

    found, table = thesis_like_config(results, name), thesis_like(results, name)
    if found is None or table is None:
        raise EmpcError(f"no finished robustness set of {name} yet: run the study first")
    _, config = found
    exp, out = experiment(name), thesis_like_folder(results, name)
    specs = {
        fig_id: spec
        for fig_id, spec in figure_specs().items()
        if spec.experiment == name and spec.cases and not fig_id.startswith("figS")
    }
    cases = sorted({c for spec in specs.values() for c in spec.cases})
    jobs = [Job(name, resolve(config, exp.cases[c]), trace_path(out, name, c)) for c in cases]
    run_jobs(jobs, engine, progress, f"thesis-like {name}")
    draw_figures(out, out, only=sorted(specs))
    frame, text = table
    lines = [
        f"# {exp.name}: the thesis figures on the most thesis-like parameter set",
        "",
        "An alternative calibration, not the default: the finished set of `empc robustness "
        f"{name}` on which the most thesis statements hold ({text}). Every figure below is "
        "the default figure's code run on this set (traces in `traces/`); the default "
        "figures, on the spec's calibration, are those of the report.",
        "",
        *markdown_table(frame.to_dict("records")),
        "",
    ]
    for fig_id in sorted(specs):
        lines += [f"## {fig_id}", "", f"![{fig_id}](figures/{fig_id}.png)", ""]
        lines += [CAPTIONS.get(fig_id, ""), ""]
    page = out / "README.md"
    page.write_text("\n".join(lines).rstrip() + "\n")
    return page
