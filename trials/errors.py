"""The one error the command line turns into a one-line message and exit status 2.

Bad input, in the broad sense a user meets it: a malformed spec, an impossible value, a path that
cannot be used, a run directory another run holds, a cluster that does not answer. Its message is
one line naming the field (or path, or address) and the value. Imports nothing, so every layer may
raise it.
"""


class BadInput(ValueError):
    """Input that cannot be used; the message is one line naming the field and the value."""
