"""One error type for everything the user can get wrong.

The CLI turns a `VkbdError` into one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations


class VkbdError(Exception):
    """A user-facing error: bad input file, field, key, line or option."""

    exit_code = 2
