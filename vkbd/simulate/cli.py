"""`vkbd simulate` (being built)."""

from __future__ import annotations

from vkbd.errors import VkbdError


def simulate_command() -> None:
    """Not implemented yet."""
    raise VkbdError("vkbd simulate is not implemented yet")
