"""The NumPy oracle: the same algorithms as jaxsearch, one episode or frame at a time, in
float64, sharing no code with the JAX implementation.  Tests compare the two; benchmarks quote
speed against :class:`ReferenceSearch`."""

from jaxsearch.reference.attention import (
    aim,
    backproject,
    blur,
    chroma_bins,
    correlate,
    fuse,
    pixel_voxels,
    saliency_update,
    saliency_update_bounded,
    voxel_saliency,
)
from jaxsearch.reference.expected import expected_outcome, outcome_of_looks
from jaxsearch.reference.placement import study_pick, study_sites
from jaxsearch.reference.policies import ReferenceLookahead, run_random, run_sweep
from jaxsearch.reference.recognizer import recognize
from jaxsearch.reference.relaxed import soft_outcome
from jaxsearch.reference.search import (
    EpisodeOutcome,
    ReferenceSearch,
    camera_axes,
    detection,
    dijkstra,
    faces,
    first_best,
    line_of_sight,
    probe_share,
)

__all__ = [
    "EpisodeOutcome",
    "ReferenceLookahead",
    "ReferenceSearch",
    "aim",
    "backproject",
    "blur",
    "camera_axes",
    "chroma_bins",
    "correlate",
    "detection",
    "dijkstra",
    "expected_outcome",
    "faces",
    "first_best",
    "fuse",
    "line_of_sight",
    "outcome_of_looks",
    "probe_share",
    "recognize",
    "run_random",
    "run_sweep",
    "saliency_update",
    "saliency_update_bounded",
    "soft_outcome",
    "study_pick",
    "study_sites",
    "pixel_voxels",
    "voxel_saliency",
]
