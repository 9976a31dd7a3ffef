"""Errors that the CLI turns into a one-line message and exit code 2."""


class InputError(ValueError):
    """Bad user input: a scenario field, a CLI option or a model file.

    The message names the field and the allowed range, e.g.
    ``victim.max_speed: must be > 0 (got -1.0)``.
    """


class LearningFailed(RuntimeError):
    """Algorithm 1 could not finish (e.g. the victim never reacted within the step budget)."""
