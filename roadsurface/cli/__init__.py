"""The ``roadsurface`` command line: one Typer app, one module of subcommands per domain.

Exit codes: 0 success; 1 the input is invalid (``validate`` found problems,
a model fell short); 2 usage or input error (bad file, bad option, refused
overwrite); 3 a computation failed (e.g. a simulated run went unstable).
"""

from __future__ import annotations

import typer

from . import data_cmds, eval_cmds, lstm_cmds, model_cmds, pendulum_cmds, sim_cmds

app = typer.Typer(
    name="roadsurface",
    help=(
        "Road surface (ice / wet / dry) and grip estimation from the sensors every "
        "production car has.\n\n"
        "Typical flow: simulate (or import) runs -> train a model -> evaluate it; "
        "or run the whole thesis experiment with `roadsurface reproduce`."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

for _module in (data_cmds, sim_cmds, model_cmds, lstm_cmds, eval_cmds, pendulum_cmds):
    _module.register(app)


def main() -> None:
    """Entry point of the ``roadsurface`` console script."""
    app()
