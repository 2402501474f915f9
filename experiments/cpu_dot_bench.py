"""How fast XLA multiplies the scoring's shapes in float32 and in bfloat16 (issue 6's CPU target).

    python experiments/cpu_dot_bench.py [--shapes 128x44377x74 1024x44377x64] [--json FILE]

Each shape ``E x A x R`` is a tile's product: E beliefs of A voxels against R table rows
(``[E, A] @ [A, R]``; the office's dense block has R = 74 at A = 44 377).  It is timed in float32
at full precision, as the scoring runs, and with bfloat16 inputs and float32 accumulation, the
unit of a "bf16x3" split (three such products give near-float32 accuracy).  On a CPU with AMX
(Intel Sapphire Rapids and later) the bfloat16 products run on the tile unit.  The ratio says how
much a split could save: a bf16x3 split is worth at most ratio / 3 on the products.
Best of ``--repeats`` calls, after one warm-up call; the inputs are fresh random arrays.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxsearch import results

sys.path.insert(0, str(Path(__file__).parent))
from bench import machine  # noqa: E402
from floor import best_time  # noqa: E402

CONTRACT = (((1,), (1,)), ((), ()))  # [E, A] x [R, A] -> [E, R]


def time_shape(e: int, a: int, r: int, repeats: int, rng: np.random.Generator) -> dict:
    p = jnp.asarray(rng.random((e, a), np.float32))
    w = jnp.asarray(rng.random((r, a), np.float32))
    f32 = jax.jit(lambda x, y: jax.lax.dot_general(x, y, CONTRACT, precision="highest"))
    bf16 = jax.jit(
        lambda x, y: jax.lax.dot_general(x, y, CONTRACT, preferred_element_type=jnp.float32)
    )
    t32 = best_time(f32, p, w, repeats=repeats)
    t16 = best_time(bf16, p.astype(jnp.bfloat16), w.astype(jnp.bfloat16), repeats=repeats)
    flop = 2.0 * e * a * r
    return {
        "shape": [e, a, r],
        "float32_s": t32,
        "bfloat16_s": t16,
        "float32_gflops": flop / t32 / 1e9,
        "bfloat16_gflops": flop / t16 / 1e9,
        "bfloat16_speedup": t32 / t16,
    }


def parse_shape(text: str) -> tuple[int, int, int]:
    try:
        e, a, r = (int(v) for v in text.lower().split("x"))
    except ValueError:
        msg = f"--shapes {text!r}: allowed ExAxR, e.g. 128x44377x74"
        raise argparse.ArgumentTypeError(msg) from None
    if min(e, a, r) < 1:
        raise argparse.ArgumentTypeError(f"--shapes {text!r}: every size must be >= 1")
    return e, a, r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "--shapes", nargs="+", type=parse_shape, default=[(128, 44377, 74), (1024, 44377, 64)]
    )
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    rng = np.random.default_rng()
    records = [time_shape(*shape, a.repeats, rng) for shape in a.shapes]
    print(f"machine: {machine()}")
    print("| E x A x R | float32 ms | Gflop/s | bfloat16 ms | Gflop/s | bfloat16 / float32 |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r in records:
        print(
            f"| {'x'.join(map(str, r['shape']))} | {1e3 * r['float32_s']:.2f} "
            f"| {r['float32_gflops']:.0f} | {1e3 * r['bfloat16_s']:.2f} "
            f"| {r['bfloat16_gflops']:.0f} | {r['bfloat16_speedup']:.2f}x |"
        )
    if a.json:
        results.write_json({"machine": machine(), "records": records}, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
