"""`vkbd layout validate|compile|show`."""

from __future__ import annotations

from pathlib import Path

import typer

from vkbd.errors import VkbdError
from vkbd.layout.io import load_layout
from vkbd.layout.schema import Layout
from vkbd.files import atomic_write, check_output

layout_app = typer.Typer(no_args_is_help=True)


def load_reachable(path: Path) -> Layout:
    """The layout at `path`, refused (one line per key) if the arm cannot reach every key."""
    from vkbd.model.reach import check_reach

    return load_layout(path, checks=[check_reach])


@layout_app.command("validate")
def validate(layout: Path = typer.Argument(..., help="layout JSON file")) -> None:
    """Check a layout; prints one line per problem and exits 2 if there are any."""
    lay = load_reachable(layout)
    typer.echo(f"{layout}: ok — {lay.name}, {len(lay.keys)} keys, min key-centre distance "
               f"{lay.min_center_distance() * 1000:.1f} mm")


@layout_app.command("compile")
def compile_(layout: Path = typer.Argument(..., help="layout JSON file"),
             output: Path = typer.Option(..., "-o", "--output", help="MJCF file to write"),
             condition: str = typer.Option("mid-air", "--condition", help="mid-air | surface")) -> None:
    """Compile the layout with the arm into a MuJoCo MJCF model."""
    from vkbd.model.compile import build_spec, check_condition

    check_condition(condition)
    check_output(output, "-o", [layout])
    spec = build_spec(load_reachable(layout), condition)  # type: ignore[arg-type]
    spec.compile()
    xml = spec.to_xml()
    with atomic_write(output) as fh:
        fh.write(xml)
    typer.echo(f"wrote {output} ({condition})")


@layout_app.command("show")
def show(layout: Path = typer.Argument(..., help="layout JSON file"),
         output: Path = typer.Option(Path("layout.png"), "-o", "--output", help="PNG/SVG/PDF to write")) -> None:
    """Draw the layout (key outlines and labels, axes in metres)."""
    from vkbd.layout.draw import image_formats, save_layout_figure

    check_output(output, "-o", [layout])
    formats = image_formats()
    if output.suffix.lower().lstrip(".") not in formats:
        raise VkbdError(f"-o {output}: the figure's format is told by its name's ending; expected one of "
                        f"{', '.join('.' + f for f in sorted(formats))}")
    save_layout_figure(load_reachable(layout), output)
    typer.echo(f"wrote {output}")


@layout_app.command("schema")
def schema(output: Path = typer.Option(Path("docs/layout.schema.json"), "-o", "--output")) -> None:
    """Export the layout JSON Schema."""
    import json

    from vkbd.layout.schema import Layout

    check_output(output, "-o")
    with atomic_write(output) as fh:
        json.dump(Layout.model_json_schema(), fh, indent=2)
        fh.write("\n")
    typer.echo(f"wrote {output}")
