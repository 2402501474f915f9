"""Disparity on scikit-image's Middlebury motorcycle pair against its ground truth.

    python experiments/stereo_eval.py

Prints, for SGBM (``jaxsearch.robot.disparity``) at a few disparity ranges and block sizes,
the coverage (share of ground-truth pixels with an estimate), the shares of those more than
1 and 2 px off, the median absolute error and the time per pair.
"""

from __future__ import annotations

import sys
import time

from jaxsearch.robot import disparity, disparity_errors, middlebury_motorcycle


def main() -> int:
    left, right, truth, _ = middlebury_motorcycle()
    print("| max disparity | block | coverage | > 1 px | > 2 px | median error px | ms / pair |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for max_disparity in (64, 128):
        for block in (3, 5, 7):
            disparity(left, right, max_disparity, block)
            t0 = time.perf_counter()
            disp = disparity(left, right, max_disparity, block)
            ms = 1e3 * (time.perf_counter() - t0)
            e = disparity_errors(disp, truth)
            print(
                f"| {max_disparity} | {block} | {e['coverage']:.1%} | {e['bad1']:.1%} "
                f"| {e['bad2']:.1%} | {e['median_px']:.3f} | {ms:.0f} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
