"""The `hide` command line: a thin shell over the library. Each command module parses options, calls one
library function and prints. User mistakes (`HideError`) become one line on stderr and exit code 2."""

from __future__ import annotations

import sys

import typer

from hidecli import __version__
from hidecli.cli.app import app
from hidecli.errors import HideError

# Command modules register themselves on `app` when imported.
from hidecli.cli import layouts_cmd, envs_cmd, train_cmd, zoo_cmd, eval_cmd  # noqa: F401,E402


def _version(value: bool) -> None:
    if value:
        typer.echo(f"hide {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", help="Print the version and exit.",
                                       callback=_version, is_eager=True)) -> None:
    """HiDe: hierarchical RL with a value-propagation planner and a goal-conditioned controller."""


def main(argv: list[str] | None = None) -> int:
    try:
        rv = app(args=argv, standalone_mode=False, prog_name="hide")
    except HideError as e:
        print(f"hide: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hide: interrupted", file=sys.stderr)
        return 130
    except typer.Exit as e:
        return e.exit_code
    except SystemExit as e:
        return int(e.code or 0)
    except Exception as e:  # usage errors from typer's (bundled) click
        if hasattr(e, "show") and hasattr(e, "exit_code"):
            e.show()
            return int(e.exit_code) if e.exit_code else 2
        if type(e).__name__ == "Abort":
            print("hide: aborted", file=sys.stderr)
            return 1
        raise
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
