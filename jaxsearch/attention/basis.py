"""The ICA filter bank of AIM, learned by this project from real photographs.

:func:`learn_basis` samples RGB patches (default 9 x 9 x 3: about 6% of a 160 px frame's
width, as Bruce & Tsotsos' 21 px patches are of their halved photos) at uniform random places in
the colour photographs that scikit-image ships (astronaut, chelsea, coffee, rocket; each shrunk
by 3, to about a rendered frame's size), keeps the principal components that explain 95% of
the patch variance, and runs FastICA (scikit-learn) on them.  docs/attention.md says why this
basis ships (it pops out orientation in dense arrays; 21 px patches did not).  The rows of
the unmixing matrix are the filters: the response of filter k to a patch x is
``filters[k] . (x - mean)``.

The learned bank ships as ``jaxsearch/data/aim_basis.npy`` (f32[K, P, P, 3]) with its metadata
in ``aim_basis.json`` (patch size, variance kept, images, patch count, seed, versions);
:func:`load_basis` reads it.  The bank before (32 filters of 21 x 21 px from photos halved)
ships too, as ``aim_basis_21px``, for ablations (:data:`BASES`).  Re-learn them with::

    python experiments/learn_basis.py --out jaxsearch/data
    python experiments/learn_basis.py --patch 21 --downsample 2 --name aim_basis_21px

Learning needs the ``basis`` extra (scikit-image, scikit-learn); loading needs only NumPy.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
BASIS_NAME = "aim_basis"
BASES = {"9px": BASIS_NAME, "21px": "aim_basis_21px"}
"""The shipped banks by name (``AttentionConfig.basis``; files in :data:`DATA_DIR`); the first
is the default.  "21px" is the bank before issue 24 item 7, kept for ablations."""
PHOTOS = ("astronaut", "chelsea", "coffee", "rocket")


@dataclasses.dataclass(frozen=True)
class BasisSpec:
    """How a basis is learned (all of it is recorded in the metadata).

    Attributes:
        patch_px: patch edge (px).
        variance_kept: fraction of the patch variance the kept principal components explain.
        photos: names of ``skimage.data`` colour photographs to sample.
        downsample: integer factor each photo is shrunk by (anti-aliased) before sampling.
        patches_per_photo: patches drawn from each photo.
        seed: seed of the patch positions and of FastICA.
        max_iter, tol: FastICA's iteration bound and tolerance.
    """

    patch_px: int = 9
    variance_kept: float = 0.95
    photos: tuple[str, ...] = PHOTOS
    downsample: int = 3
    patches_per_photo: int = 5000
    seed: int = 0
    max_iter: int = 1000
    tol: float = 1e-4

    def __post_init__(self) -> None:
        if not (isinstance(self.patch_px, int) and 3 <= self.patch_px <= 64):
            raise ValueError(f"BasisSpec.patch_px = {self.patch_px!r}; allowed int in [3, 64]")
        if not 0.5 <= self.variance_kept < 1.0:
            raise ValueError(
                f"BasisSpec.variance_kept = {self.variance_kept!r}; allowed [0.5, 1.0)"
            )
        if not (isinstance(self.downsample, int) and 1 <= self.downsample <= 8):
            raise ValueError(f"BasisSpec.downsample = {self.downsample!r}; allowed int in [1, 8]")
        if not (isinstance(self.patches_per_photo, int) and self.patches_per_photo >= 100):
            raise ValueError(
                f"BasisSpec.patches_per_photo = {self.patches_per_photo!r}; allowed int >= 100"
            )


def sample_patches(spec: BasisSpec) -> np.ndarray:
    """f64[N, P * P * 3] patches (values in [0, 1]) from the spec's photographs."""
    import skimage.data
    import skimage.transform

    rng = np.random.default_rng(spec.seed)
    p = spec.patch_px
    rows = []
    for name in spec.photos:
        img = np.asarray(getattr(skimage.data, name)(), np.float64)[..., :3] / 255.0
        if spec.downsample > 1:
            img = skimage.transform.rescale(
                img, 1.0 / spec.downsample, channel_axis=-1, anti_aliasing=True
            )
        h, w, _ = img.shape
        r = rng.integers(0, h - p + 1, spec.patches_per_photo)
        c = rng.integers(0, w - p + 1, spec.patches_per_photo)
        ii = r[:, None, None] + np.arange(p)[None, :, None]
        jj = c[:, None, None] + np.arange(p)[None, None, :]
        rows.append(img[ii, jj].reshape(spec.patches_per_photo, -1))
    return np.concatenate(rows)


def learn_basis(spec: BasisSpec | None = None) -> tuple[np.ndarray, dict]:
    """Learn the filters: (f32[K, P, P, 3], metadata dict).  K is the number of principal
    components that explain ``spec.variance_kept`` of the variance.  Each filter's sign is fixed
    so that its largest-magnitude weight is positive (ICA leaves signs free; AIM is blind to
    them), which makes the result comparable across runs."""
    import sklearn
    from sklearn.decomposition import FastICA

    spec = spec or BasisSpec()
    x = sample_patches(spec)
    centered = x - x.mean(axis=0)
    eig = np.linalg.eigvalsh(centered.T @ centered / len(x))[::-1]
    share = np.cumsum(eig) / eig.sum()
    k = int(np.searchsorted(share, spec.variance_kept) + 1)
    ica = FastICA(
        n_components=k,
        whiten="unit-variance",
        random_state=spec.seed,
        max_iter=spec.max_iter,
        tol=spec.tol,
    )
    ica.fit(x)
    filters = ica.components_  # (K, P*P*3): source = filters @ (x - mean)
    peak = np.take_along_axis(filters, np.abs(filters).argmax(axis=1)[:, None], axis=1)
    filters = filters * np.sign(peak)
    p = spec.patch_px
    meta = {
        **{n: list(v) if isinstance(v, tuple) else v for n, v in dataclasses.asdict(spec).items()},
        "num_filters": k,
        "variance_explained": float(share[k - 1]),
        "num_patches": int(len(x)),
        "ica_iterations": int(ica.n_iter_),
        "shape": [k, p, p, 3],
        "layout": "filters[k, row, col, channel] (RGB in [0, 1]); response = sum(filter * patch)",
        "sklearn": sklearn.__version__,
        "numpy": np.__version__,
    }
    return filters.reshape(k, p, p, 3).astype(np.float32), meta


def save_basis(
    filters: np.ndarray, meta: dict, out_dir: str | os.PathLike, name: str = BASIS_NAME
) -> Path:
    """Write ``NAME.npy`` and ``NAME.json`` into ``out_dir`` (atomically)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for suffix, write in (
        (".npy", lambda f: np.save(f, filters)),
        (".json", lambda f: f.write(json.dumps(meta, indent=2).encode() + b"\n")),
    ):
        fd, tmp = tempfile.mkstemp(dir=out, suffix=suffix)
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o644)
        os.replace(tmp, out / f"{name}{suffix}")
    return out / f"{name}.npy"


def basis_path(name: str) -> Path:
    """The ``.npy`` of the shipped bank ``name`` (a key of :data:`BASES`)."""
    if name not in BASES:
        raise ValueError(f"basis = {name!r}; allowed {tuple(BASES)}")
    return DATA_DIR / f"{BASES[name]}.npy"


def load_basis(path: str | os.PathLike | None = None) -> tuple[np.ndarray, dict]:
    """The shipped default (or given ``.npy``) filter bank f32[K, P, P, 3] and its metadata."""
    npy = Path(path) if path is not None else DATA_DIR / f"{BASIS_NAME}.npy"
    if not npy.is_file():
        raise FileNotFoundError(f"AIM basis {npy} not found; learn one with {__name__}")
    filters = np.load(npy, allow_pickle=False).astype(np.float32)
    if filters.ndim != 4 or filters.shape[3] != 3 or filters.shape[1] != filters.shape[2]:
        raise ValueError(f"AIM basis {npy} has shape {filters.shape}; expected (K, P, P, 3)")
    meta_path = npy.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    return filters, meta
