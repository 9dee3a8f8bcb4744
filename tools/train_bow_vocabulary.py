"""Train the bag-of-words vocabulary of ``omnivo.vo.bow`` on renders that are not evaluation sequences.

    python tools/train_bow_vocabulary.py [--root /tmp/omnivo_bow_train] [--words 1000] [--every 4]
                                         [--seed 0] [--out omnivo/vo/bow_vocabulary.npz]
                                         [--json results/bow_vocabulary.json]

Renders the training sequences when missing (``omnivo synth sequence ROOT/NAME --frames 80 --size
512x256 --no-extras`` plus each one's layout and seed below: random walks, seeds that no evaluation
sequence of ``tools/loop_figures.py`` or ``tools/place_recognition_figures.py`` uses), takes every
``--every``-th bottom image, at 512 × 256 and downsampled to 256 × 128 (the two evaluated sizes),
extracts ORB on the cubemap faces (``BowDescriber.features``), trains a flat vocabulary by k-majority
(``bow.train_vocabulary``, deterministic for ``--seed``) and writes it (words and idf, compressed)
and results/bow_vocabulary.json (counts, file size, training time).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from omnivo.io.sequence import open_sequence
from omnivo.vo.bow import VOCABULARY_FILE, BowDescriber, Vocabulary, train_vocabulary

TRAIN_SIZE = "512x256"
TRAIN_FRAMES = 80
TRAIN_SEQUENCES = {
    "indoor_s21": ["--layout", "indoor", "--seed", "21"],
    "outdoor_s21": ["--layout", "outdoor", "--seed", "21"],
    "indoor_s22": ["--layout", "indoor", "--seed", "22"],
    "outdoor_s22": ["--layout", "outdoor", "--seed", "22"],
}
"""Name → ``omnivo synth sequence`` options: random walks with seeds no evaluation sequence uses."""
HALF = 0.5
"""Each training image is also used downsampled by this factor (the 256 × 128 evaluation size)."""
OUT = Path("results/bow_vocabulary.json")


def render(root: Path, name: str) -> Path:
    path = root / name
    if not (path / "groundtruth.tum").exists():
        subprocess.run([sys.executable, "-m", "omnivo.cli.main", "synth", "sequence", str(path), "--frames",
                        str(TRAIN_FRAMES), "--size", TRAIN_SIZE, "--no-extras", "--overwrite", *TRAIN_SEQUENCES[name]],
                       check=True)
    return path


def training_descriptors(root: Path, every: int) -> list[np.ndarray]:
    """ORB descriptors (M, 32) of every training image (each sequence's every Nth frame, both sizes)."""
    from tqdm import tqdm

    describer = BowDescriber(Vocabulary(np.zeros((1, 32), np.uint8), np.ones(1, np.float32)))
    out = []
    for name in TRAIN_SEQUENCES:
        seq = open_sequence(render(root, name))
        for i in tqdm(range(0, len(seq), every), desc=f"ORB {name}", unit="frame"):
            grey = cv2.cvtColor(seq[i].bottom, cv2.COLOR_RGB2GRAY)
            out.append(describer.features(grey))
            out.append(describer.features(cv2.resize(grey, None, fx=HALF, fy=HALF, interpolation=cv2.INTER_AREA)))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=Path("/tmp/omnivo_bow_train"))
    p.add_argument("--words", type=int, default=1000)
    p.add_argument("--every", type=int, default=4)
    p.add_argument("--iterations", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=VOCABULARY_FILE)
    p.add_argument("--json", type=Path, default=OUT, help="the figures of the training")
    args = p.parse_args(argv)
    images = training_descriptors(args.root, args.every)
    t0 = time.perf_counter()
    vocab = train_vocabulary(images, args.words, args.iterations, args.seed)
    seconds = time.perf_counter() - t0
    vocab.save(args.out)
    doc = {"command": "python tools/train_bow_vocabulary.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "sequences": {n: f"omnivo synth sequence ROOT/{n} --frames {TRAIN_FRAMES} --size {TRAIN_SIZE} --no-extras "
                         + " ".join(o) for n, o in TRAIN_SEQUENCES.items()},
           "images": len(images), "descriptors": int(sum(len(d) for d in images)), "words": len(vocab),
           "iterations": args.iterations,
           "seed": args.seed, "training_seconds": round(seconds, 2), "file": args.out.name,
           "file_bytes": args.out.stat().st_size}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
