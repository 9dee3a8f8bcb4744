"""Keep a pool of fresh rendered pairs with their sgbm results for the ``refine`` stage (issue 19).

    python tools/refine_pool.py POOL [--seed 1000] [--size 512x256] [--keep 800] [--scenes N]
    python tools/refine_pool.py POOL --from-pairs PAIRS_DIR [--max-pairs N]   # held-out pairs
    ... --normals     # also the normal prior of every pair (model.normal_prior: the ablation)

Without ``--scenes`` it renders until interrupted (run it beside ``omnivo train --stage refine``; the
training re-lists the pool every epoch), continuing after the newest file already in POOL.
Layout of the pool files: :mod:`omnivo.train.refine_data`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from omnivo.train.refine_data import PoolConfig, pool_from_pairs, produce_pool  # noqa: E402


def main(argv=None) -> int:
    import cv2

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("pool")
    ap.add_argument("--seed", type=int, default=PoolConfig.seed)
    ap.add_argument("--size", default=f"{PoolConfig.width}x{PoolConfig.height}", help="WIDTHxHEIGHT")
    ap.add_argument("--keep", type=int, default=PoolConfig.keep, help="pairs kept (0 = all)")
    ap.add_argument("--scenes", type=int, default=None, help="scenes to render (default: until interrupted)")
    ap.add_argument("--from-pairs", default=None, help="convert this pairs folder instead of rendering")
    ap.add_argument("--max-pairs", type=int, default=None)
    ap.add_argument("--normals", action="store_true",
                    help="also store the bundled normal network's heading-aligned normals of each bottom image")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    if args.normals:
        import torch

        torch.set_num_threads(1)  # the producer runs beside the training
    if args.from_pairs:
        n = pool_from_pairs(args.from_pairs, args.pool, args.max_pairs, normals=args.normals)
    else:
        w, h = (int(x) for x in args.size.lower().split("x"))
        n = produce_pool(args.pool, PoolConfig(seed=args.seed, width=w, height=h, keep=args.keep), args.scenes,
                         normals=args.normals)
    print(f"wrote {n} pool pairs to {args.pool}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
