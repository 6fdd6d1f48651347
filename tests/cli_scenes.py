"""The small scene the command-line tests render and probe (importable from every test folder)."""

from __future__ import annotations


def small_scene(*, size: str = "width = 8\nheight = 6", light: str = 'type = "point"\nposition = [1, 1, 3]',
                render: str = "spp = 1") -> str:
    """TOML of a Lambert icosphere before a camera, with ``light`` and a ``[render]`` table."""
    return f"""\
[camera]
position = [0, 0, 4]
look_at = [0, 0, 0]
{size}

[materials.white]
brdf = "lambert"

[[objects]]
mesh = "sphere"
subdivisions = 1
material = "white"

[[lights]]
{light}

[render]
{render}
"""
