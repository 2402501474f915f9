"""Regenerate the built-in MJCF offices: ``python -m jaxsearch.scenes.make_builtin``.

office1 (small, 4 x 3.5 m), office2 (medium, 6 x 5 m), office3 (large, 9 x 7 m), each from a fixed
seed of the procedural generator with a target placed on a supporting surface.
"""

from __future__ import annotations

from pathlib import Path

from jaxsearch.scenes.generate import write_office_mjcf

OFFICES = {"office1": (101, (4.0, 3.5)), "office2": (202, (6.0, 5.0)), "office3": (303, (9.0, 7.0))}


def main() -> None:
    out = Path(__file__).parent / "builtin"
    for name, (seed, size) in OFFICES.items():
        print(write_office_mjcf(seed, size, out / f"{name}.xml", name=name))


if __name__ == "__main__":
    main()
