"""Errors a user can cause. The CLI turns every `HideError` into one line on stderr and exit code 2."""


class HideError(Exception):
    """A mistake in user input (a file, a field, an option). Never a bug in hide itself."""


class LayoutError(HideError):
    """A layout file or layout parameter is invalid."""


class EnvError(HideError):
    """An environment was asked for something it cannot do (e.g. a layout that does not fit the agent)."""


class ArtifactError(HideError):
    """A trained-layer artifact is missing, corrupt, of an unknown format, or does not fit."""


def refuse_unknown_fields(cls, d, prefix: str, error: type[HideError] = HideError) -> None:
    """Raise ``error("<prefix> a, b")`` when the dict ``d`` has keys that are not fields of the dataclass
    ``cls`` (the strict half of every config's ``from_dict``)."""
    import dataclasses

    unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise error(f"{prefix} {', '.join(unknown)}")
