"""Learn AIM's ICA filter bank from scikit-image's photographs and write it (atomically).

    python experiments/learn_basis.py --out jaxsearch/data            # the shipped default
    python experiments/learn_basis.py --patch 21 --downsample 2 --name aim_basis_21px

Needs the ``basis`` extra (scikit-image, scikit-learn).  :mod:`jaxsearch.attention.basis` says
what is learned; docs/attention.md why the 9 x 9 px bank ships.
"""

from __future__ import annotations

import argparse

from jaxsearch.attention.basis import BASIS_NAME, DATA_DIR, BasisSpec, learn_basis, save_basis


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Learn AIM's ICA basis from skimage photos.")
    parser.add_argument("--out", default=str(DATA_DIR), help="output folder")
    parser.add_argument("--patch", type=int, default=BasisSpec.patch_px, help="patch edge (px)")
    parser.add_argument("--variance", type=float, default=BasisSpec.variance_kept)
    parser.add_argument("--downsample", type=int, default=BasisSpec.downsample)
    parser.add_argument("--patches-per-photo", type=int, default=BasisSpec.patches_per_photo)
    parser.add_argument("--name", default=BASIS_NAME, help="file name (without .npy / .json)")
    parser.add_argument("--seed", type=int, default=BasisSpec.seed)
    args = parser.parse_args(argv)
    try:
        spec = BasisSpec(
            patch_px=args.patch,
            variance_kept=args.variance,
            downsample=args.downsample,
            patches_per_photo=args.patches_per_photo,
            seed=args.seed,
        )
    except ValueError as e:  # its message names the field and the range
        parser.error(str(e))
    filters, meta = learn_basis(spec)
    path = save_basis(filters, meta, args.out, args.name)
    print(
        f"{path}: {meta['num_filters']} filters of {spec.patch_px} x {spec.patch_px} x 3, "
        f"{meta['variance_explained']:.3f} of the variance, {meta['ica_iterations']} iterations"
    )


if __name__ == "__main__":
    main()
