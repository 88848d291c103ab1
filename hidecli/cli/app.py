"""The Typer application object every command module adds its commands to."""

from __future__ import annotations

import typer

app = typer.Typer(
    name="hide",
    help="HiDe: layouts, MuJoCo agents, planning and control layers, a zoo, composition and evaluation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
zoo_app = typer.Typer(help="List, inspect, verify, push and pull trained layers.", no_args_is_help=True)
train_app = typer.Typer(help="Train the control layer, the planning layer, or both (HiDe).", no_args_is_help=True)
app.add_typer(zoo_app, name="zoo")
app.add_typer(train_app, name="train")
