"""Model subcommands: ``roadsurface examples ...`` (the worked examples of Chapter 4)."""

from __future__ import annotations

from pathlib import Path

import typer

from ._common import console, say, user_errors

examples_app = typer.Typer(
    name="examples",
    help=(
        "Worked examples of Chapter 4 (instance-based learning), each writing its figures.\n\n"
        "  roadsurface examples knn --out figs          # Table 4.1, K = 5, Figure 4.1\n"
        "  roadsurface examples nw-parabola --out figs  # Figures 4.3-4.5"
    ),
    no_args_is_help=True,
)


@examples_app.command("knn")
def knn_cmd(
    out: Path = typer.Option(..., "--out", help="Folder for figure_4_1_knn.png and knn_example.json."),
    force: bool = typer.Option(False, "--force", help="Overwrite existing outputs."),
) -> None:
    """K-NN on Table 4.1 with K = 5: the query (240, 250) is Blue (Sec. 4.1, Figure 4.1)."""
    from ..models.examples import knn_example

    with user_errors():
        res = knn_example(out, force=force)
    votes = ", ".join(f"{k} {v}" for k, v in res["votes"].items())
    console.print(f"query {tuple(res['query'])}, K = {res['k']}: [bold]{res['prediction']}[/] ({votes})")
    say(f"wrote {out / res['figure']} and {out / 'knn_example.json'}")


@examples_app.command("nw-parabola")
def nw_parabola_cmd(
    out: Path = typer.Option(..., "--out", help="Folder for Figures 4.3-4.5 (PNG) and nw_parabola.json."),
    seed: int = typer.Option(0, help="Seed of the training noise."),
    force: bool = typer.Option(False, "--force", help="Overwrite existing outputs."),
) -> None:
    """Nadaraya-Watson on f(x) = x - x^2 with N(0, 100) noise (variance 100, std 10).

    Training: 101 samples at x = -50, -49, ..., 50. Predictions: 25 equally
    spaced points on [-50, 50], Gaussian kernel, bandwidths 1.9 (Figure 4.3),
    0.5 (overfit, 4.4) and 4 (underfit, 4.5).
    """
    from ..models.examples import nw_parabola_example

    with user_errors():
        res = nw_parabola_example(out, force=force, seed=seed)
    for fig, st in res["figures"].items():
        console.print(
            f"Figure {fig}: sigma = {st['bandwidth']:g}, RMSE (interior 23) {st['rmse_interior']:.2f}, "
            f"central bias {st['mean_error_central']:.2f} (theory {st['bias_theory_central']:.2f}) "
            f"-> {out / st['figure']}"
        )


def register(app: typer.Typer) -> None:
    """Add the ``examples`` sub-app to ``app``."""
    app.add_typer(examples_app, name="examples")
