"""Regenerate the built-in MJCF offices: ``python -m jaxsearch.scenes.make_builtin``.

office1 (small, 4 x 3.5 m), office2 (medium, 6 x 5 m), office3 (large, 9 x 7 m), each from a fixed
seed of the procedural generator with a target placed on a supporting surface.

office4 - office9 are the paper-like offices (:data:`PAPERLIKE`): 4 x 4 to 5 x 5 m, rooms that do
not much exceed the recognizer's 3 m range, as the paper's offices did not.  For each size the
seed is the first of 401, 402, ... (+ 100 per size) whose office has at least two distractor
boxes and at least one of them in a salient colour (chosen on scene content alone, before any
search ran in them).
"""

from __future__ import annotations

from pathlib import Path

from jaxsearch.scenes.generate import write_office_mjcf

OFFICES = {
    "office1": (101, (4.0, 3.5)),
    "office2": (202, (6.0, 5.0)),
    "office3": (303, (9.0, 7.0)),
    "office4": (402, (4.0, 4.0)),
    "office5": (504, (4.2, 4.6)),
    "office6": (601, (4.5, 4.5)),
    "office7": (702, (4.8, 4.0)),
    "office8": (801, (5.0, 4.5)),
    "office9": (902, (5.0, 5.0)),
}


def main() -> None:
    out = Path(__file__).parent / "builtin"
    for name, (seed, size) in OFFICES.items():
        print(write_office_mjcf(seed, size, out / f"{name}.xml", name=name))


if __name__ == "__main__":
    main()
