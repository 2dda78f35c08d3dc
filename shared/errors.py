"""The error the CLI shows as a plain message: bad input, named."""


class InputError(ValueError):
    """Bad or missing input; the message names the input (file, frame, field)."""
