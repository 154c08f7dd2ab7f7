"""Layouts: declarative keyboards (schema), loading with clear errors, drawing."""

from vkbd.layout.io import default_layout, load_layout, parse_layout
from vkbd.layout.schema import SPACE, Key, Layout, Pose, mirror_keyboard_xy, mirror_layout

__all__ = ["SPACE", "Key", "Layout", "Pose", "default_layout", "load_layout", "parse_layout",
           "mirror_layout", "mirror_keyboard_xy"]
