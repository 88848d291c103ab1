"""Commands of this area (filled in by its owner)."""
from hidecli.cli.app import app  # noqa: F401
