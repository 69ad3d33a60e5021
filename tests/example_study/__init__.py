"""A tiny example study (docs/architecture.md, "Adding an experiment"): a first-order plant
x+ = a x + b u + w under a proportional controller, one case, one figure, one claim. Its
folder and its spec are all it needs; the test registers it (the package studies are found
by their folder)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from empc_cli.core.runner import Experiment

NAME = "example"
TITLE = "First-order plant under proportional control (example study)"
ORDER = "9"
SPEC = Path(__file__).with_name("example.toml")


def experiment() -> Experiment:
    from empc_cli.core.runner import Experiment, FigureSpec

    from . import study

    return Experiment(
        name=NAME,
        title=TITLE,
        run=study.run,
        case_of=lambda config: "step",
        cases={"step": {}},
        figures={"step": ("figX_01",)},
        steps_of=lambda config: int(config["run"]["steps"]),
        figure_specs=lambda: {"figX_01": FigureSpec("figX_01", NAME, ("step",), study.draw)},
        claims=lambda: [study.CLAIM],
        captions=lambda: {"figX_01": "First-order plant under P control: the state over time."},
    )
