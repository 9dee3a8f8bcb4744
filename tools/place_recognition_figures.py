"""Place recognition figures: the Fourier descriptor (``vo.place_recognition``) against the bag of
ORB words on the cubemap faces (``vo.bow``), on the loop-closure renders.

    python tools/place_recognition_figures.py [--root /tmp/omnivo_place] [--sizes 256x128 512x256]
                                              [--every 5] [--sequences NAME ...] [--vocabulary NPZ]
                                              [--out results/place_recognition.json]

Renders the sequences when missing (``omnivo synth sequence ROOT/SIZE/NAME --frames 400 --size SIZE
--no-extras`` plus the options of ``tools/loop_figures.py``'s SEQUENCES: two-lap walks indoors and
outdoors, the no-revisit arc, the twin rooms).  Every ``--every``-th frame is a keyframe: it is
described with both descriptors and queries its own database (``KeyframeDatabase`` /
``BowDatabase``) for the most similar keyframe more than ``GAP_FRAMES`` older, then joins it; each
query is asked twice, as rendered and turned by a random yaw (a whole-column roll that is no
multiple of 90°: the laps pass their places facing the same way, a revisit may face any way).  A
third ranking, ``fourier_then_bow``, re-ranks the Fourier top 3 by the BoW similarity after turning
the query by the Fourier yaw.  Ground truth: a query *revisits* when some such keyframe lies within
``REVISIT_RADIUS_M`` (any heading); its top-1 is *right* when that keyframe does.

Per size, pooled over the laps and the no-revisit arc (the twin rooms are reported apart: every
candidate there is another place that looks the same, which only verification can reject): the
precision-recall curve of thresholding the top-1 score, recall at 100 % precision, average precision
(the area under that curve), top-1 precision (right top-1s among revisiting queries), the same without the queries
whose wrong top-1 is a near miss (within ``NEAR_MISS_M``), and how many
twin-room queries score above the 100 %-precision threshold; heading invariance (similarity of an
image to itself rolled by yaws of multiples of 90° and arbitrary yaws, and whether that beats every
keyframe farther than the radius); time per descriptor and per query (also against a database of
``CAPACITY`` keyframes), wall and CPU; bytes per keyframe.  Writes results/place_recognition.json and
the PR curves as results/place_recognition.png.  Timings on a loaded machine: read the CPU times
and the ratios.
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
from omnivo.vo import bow, place_recognition
from omnivo.vo.config import LoopConfig

sys.path.insert(0, str(Path(__file__).parent))
from loop_figures import SEQUENCES as LOOP_SEQUENCES  # noqa: E402  (one home for the sequences' options)

FRAMES = 400
NAMES = ("indoor_laps", "outdoor_laps", "outdoor_arc_no_revisit", "twins_aliasing")
"""The evaluated sequences (options from loop_figures.SEQUENCES)."""
GAP_FRAMES = 100
"""Candidates are keyframes more than this many frames older than the query (``LoopConfig.skip_recent_frames``)."""
REVISIT_RADIUS_M = 0.5
"""A candidate within this distance of the query is the same place (any heading)."""
NEAR_MISS_M = 1.0
"""A wrong top-1 this close is a near miss (the verification accepts loops up to
``LoopConfig.max_translation_m``): a second curve leaves such queries out."""
HEADING_EVERY = 4
"""Heading invariance is measured on every this-many-th keyframe …"""
HEADING_ROLLS = 6
"""… rolled by this many random whole-column yaws (not multiples of 90°) and by 90°, 180°, 270°."""
CAPACITY = 2000
"""The query time is also measured against a database of this many keyframes (``LoopConfig.capacity``)."""
TIMED_QUERIES = 20
SEED = 0
ALIASING = ("twins_aliasing",)
"""Sequences whose every candidate is another place that looks the same: reported apart (no appearance
descriptor can tell the twin rooms apart; verification and the χ² gate must)."""
OUT = Path("results/place_recognition.json")


def render(root: Path, size: str, name: str) -> Path:
    path = root / size / name
    if not (path / "groundtruth.tum").exists():
        subprocess.run([sys.executable, "-m", "omnivo.cli.main", "synth", "sequence", str(path), "--frames", str(FRAMES),
                        "--size", size, "--no-extras", "--overwrite", *LOOP_SEQUENCES[name]], check=True)
    return path


class Descriptors:
    """The two descriptors behind one interface: describe (timed), similarity, a database, bytes."""

    def __init__(self, vocabulary: Path = bow.VOCABULARY_FILE):
        self.bow = bow.BowDescriber(bow.Vocabulary.load(vocabulary))
        self.vocabulary_bytes = vocabulary.stat().st_size
        self.seconds = {k: {"wall": [], "cpu": []} for k in KINDS}

    def describe(self, grey: np.ndarray) -> dict:
        out = {}
        for kind, fn in (("fourier", place_recognition.describe), ("bow", self.bow)):
            t0, c0 = time.perf_counter(), time.process_time()
            out[kind] = fn(grey)
            self.seconds[kind]["cpu"].append(time.process_time() - c0)
            self.seconds[kind]["wall"].append(time.perf_counter() - t0)
        return out

    @staticmethod
    def similarity(kind: str, a, b) -> float:
        return (place_recognition.similarity if kind == "fourier" else bow.similarity)(a, b)

    @staticmethod
    def database(kind: str):
        return place_recognition.KeyframeDatabase() if kind == "fourier" else bow.BowDatabase()

    @staticmethod
    def nbytes(kind: str, d) -> int:
        return d.magnitude.nbytes + d.spectrum.nbytes if kind == "fourier" else d.nbytes


KINDS = ("fourier", "bow")
HYBRID = "fourier_then_bow"
"""The Fourier descriptor's top ``LoopConfig.candidates`` re-ranked by the BoW similarity after turning
the query to each one's heading by the Fourier yaw (``bow.heading_aligned_similarity``)."""
QUERY_KINDS = (*KINDS, HYBRID)
VARIANTS = ("as_rendered", "random_yaw")
"""Each query as rendered and turned by a random yaw (a revisit may face any way)."""


def random_yaw_columns(width: int, rng) -> int:
    """A random whole-column yaw that is not a multiple of 90° (which would permute the cubemap faces)."""
    while (cols := int(rng.integers(1, width))) % (width // 4) == 0:
        pass
    return cols


def evaluate_sequence(path: Path, every: int, desc: Descriptors, rng) -> dict:
    """Queries of one sequence, as rendered and turned by a random yaw: per kind the top-1 scores,
    right or not, and whether a revisit exists."""
    from tqdm import tqdm

    seq = open_sequence(path)
    pos = seq.gt_poses[:, :3, 3]
    frames = list(range(0, len(seq), every))
    greys, descs = [], []
    for i in tqdm(frames, desc=f"describe {path.parent.name}/{path.name}", unit="kf"):
        greys.append(cv2.cvtColor(seq[i].bottom, cv2.COLOR_RGB2GRAY))
        descs.append(desc.describe(greys[-1]))
    dbs = {k: desc.database(k) for k in KINDS}
    queries = {v: {k: {"score": [], "right": [], "revisit": [], "query": [], "match": [], "distance_m": []}
                   for k in QUERY_KINDS}
               for v in VARIANTS}
    hybrid_seconds = []
    at = {i: n for n, i in enumerate(frames)}
    for n, i in enumerate(tqdm(frames, desc=f"query {path.parent.name}/{path.name}", unit="kf")):
        older = [frames[m] for m, j in enumerate(frames) if j < i - GAP_FRAMES]
        if older:
            revisit = bool(np.min(np.linalg.norm(pos[older] - pos[i], axis=1)) <= REVISIT_RADIUS_M)
            turned_grey = np.roll(greys[n], random_yaw_columns(greys[n].shape[1], rng), axis=1)
            turned = desc.describe(turned_grey)
            for v, d, grey in (("as_rendered", descs[n], greys[n]), ("random_yaw", turned, turned_grey)):
                c0 = time.process_time()
                hybrid = max(((bow.heading_aligned_similarity(desc.bow, grey, d["fourier"], descs[at[j]]["fourier"],
                                                              descs[at[j]]["bow"]), j)
                              for j, _ in dbs["fourier"].query(d["fourier"], before=i, skip_recent=GAP_FRAMES,
                                                               top=LoopConfig().candidates)), key=lambda t: t[0])
                hybrid_seconds.append(time.process_time() - c0)
                for k in QUERY_KINDS:
                    (j, score), = [hybrid[::-1]] if k == HYBRID else dbs[k].query(d[k], before=i,
                                                                                   skip_recent=GAP_FRAMES, top=1)
                    q = queries[v][k]
                    q["score"].append(score)
                    q["distance_m"].append(round(float(np.linalg.norm(pos[j] - pos[i])), 3))
                    q["right"].append(q["distance_m"][-1] <= REVISIT_RADIUS_M)
                    q["revisit"].append(revisit)
                    q["query"].append(i)
                    q["match"].append(j)
        for k in KINDS:
            dbs[k].add(i, descs[n][k])
    return {"queries": queries, "heading": heading(greys, descs, pos[frames], desc, rng),
            "bytes": {k: [desc.nbytes(k, d[k]) for d in descs] for k in KINDS}, "dbs": dbs, "descs": descs,
            "hybrid_cpu_s": hybrid_seconds}


def heading(greys, descs, pos, desc: Descriptors, rng) -> dict:
    """Similarity of keyframes to themselves rolled by yaws, and whether it beats every other place."""
    out = {k: {"quarter": [], "arbitrary": [], "beats_other_places": []} for k in KINDS}
    for n in range(0, len(greys), HEADING_EVERY):
        w = greys[n].shape[1]
        quarter = w // 4
        arbitrary = [random_yaw_columns(w, rng) for _ in range(HEADING_ROLLS)]
        far = [m for m in range(len(greys)) if np.linalg.norm(pos[m] - pos[n]) > REVISIT_RADIUS_M]
        for cols, group in [(c, "quarter") for c in (quarter, 2 * quarter, 3 * quarter)] + \
                           [(int(c), "arbitrary") for c in arbitrary]:
            rolled = desc.describe(np.roll(greys[n], cols, axis=1))
            for k in KINDS:
                s = desc.similarity(k, descs[n][k], rolled[k])
                other = max((desc.similarity(k, descs[m][k], rolled[k]) for m in far), default=-1.0)
                out[k][group].append(s)
                out[k]["beats_other_places"].append(bool(s > other))
    return out


def pr_curve(score, right, revisit) -> dict:
    """Thresholding the top-1 score: precision and recall at every threshold, recall at 100 %
    precision, average precision, top-1 precision."""
    score, right, revisit = map(np.asarray, (score, right, revisit))
    order = np.argsort(-score, kind="stable")
    tp = np.cumsum(right[order])
    accepted = np.arange(1, len(order) + 1)
    n_rev = max(int(revisit.sum()), 1)
    precision, recall = tp / accepted, tp / n_rev
    first_false = int(np.argmin(right[order])) if not right.all() else len(order)
    return {"precision": precision.round(4).tolist(), "recall": recall.round(4).tolist(),
            "thresholds": score[order].round(4).tolist(),
            "recall_at_100_precision": round(float(tp[first_false - 1] / n_rev) if first_false else 0.0, 4),
            "threshold_at_100_precision": round(float(score[order][first_false - 1]), 4) if first_false else None,
            "average_precision": round(float(np.sum(precision * right[order]) / n_rev), 4),
            "top1_precision": round(float(right[revisit].mean()), 4) if revisit.any() else None,
            "queries": int(len(score)), "revisiting_queries": int(revisit.sum())}


def at_threshold(score, right, revisit, threshold: float) -> dict:
    score, right, revisit = map(np.asarray, (score, right, revisit))
    acc = score >= threshold
    return {"threshold": threshold, "accepted": int(acc.sum()), "false": int((acc & ~right).sum()),
            "recall": round(float((acc & right).sum() / max(revisit.sum(), 1)), 4)}


def query_seconds(kind: str, dbs: list, descs: list) -> dict:
    """Mean ms (wall and CPU) per query against the last sequence's database and against one of CAPACITY."""
    pool = [d[kind] for seq in descs for d in seq]
    big = Descriptors.database(kind)
    for n in range(CAPACITY):
        big.add(n, pool[n % len(pool)])
    out = {}
    for name, db in (("sequence_database", dbs[-1][kind]), (f"database_of_{CAPACITY}", big)):
        t0, c0 = time.perf_counter(), time.process_time()
        for n in range(TIMED_QUERIES):
            db.query(pool[n % len(pool)], before=10 ** 9, top=1)
        out[name] = {"keyframes": len(db), "wall_ms": round(1e3 * (time.perf_counter() - t0) / TIMED_QUERIES, 3),
                     "cpu_ms": round(1e3 * (time.process_time() - c0) / TIMED_QUERIES, 3)}
    return out


def pooled(runs: dict, variant: str, kind: str, names, near_misses: bool = True) -> dict:
    """Score, right, revisit of the queries of ``names``; without the near misses when asked."""
    q = {f: sum((runs[n]["queries"][variant][kind][f] for n in names), []) for f in ("score", "right", "revisit",
                                                                                      "distance_m")}
    keep = [near_misses or r or d > NEAR_MISS_M for r, d in zip(q["right"], q["distance_m"])]
    return {f: [x for x, k in zip(q[f], keep) if k] for f in ("score", "right", "revisit")}


def wrong_distances(runs: dict, v: str, k: str, names, thresholds) -> dict:
    """How far the wrong top-1s are from the query: all of them, and those that score in the top
    quarter of the queries (what a threshold would let through first)."""
    q = [runs[n]["queries"][v][k] for n in names]
    dist, right, score = (np.concatenate([x[f] for x in q]) for f in ("distance_m", "right", "score"))
    top = score >= np.quantile(thresholds, 0.75)
    out = {}
    for name, sel in (("all", ~right), ("top_quarter", ~right & top)):
        out[name] = ({"n": int(sel.sum()), "median": round(float(np.median(dist[sel])), 3),
                      "within_1m": round(float(np.mean(dist[sel] <= 1.0)), 3)} if sel.any() else {"n": 0})
    return out


def summarise(runs: dict, desc: Descriptors) -> dict:
    res = {"pooled": {}, "pooled_without_near_misses": {}, "pooled_with_aliasing": {}, "aliasing": {},
           "per_sequence": {}, "heading": {},
           "ms_per_descriptor": {}, "bytes_per_keyframe": {}, "query": {}}
    clean = [n for n in runs if n not in ALIASING]
    loop_threshold = LoopConfig().min_similarity
    for v in VARIANTS:
        for key in ("pooled", "pooled_without_near_misses", "pooled_with_aliasing", "aliasing", "per_sequence"):
            res[key][v] = {}
        for k in QUERY_KINDS:
            c = res["pooled"][v][k] = pr_curve(**pooled(runs, v, k, clean))
            c["wrong_top1_distance_m"] = wrong_distances(runs, v, k, clean, c["thresholds"])
            res["pooled_with_aliasing"][v][k] = pr_curve(**pooled(runs, v, k, list(runs)))
            lenient = pr_curve(**pooled(runs, v, k, clean, near_misses=False))
            res["pooled_without_near_misses"][v][k] = {f: lenient[f] for f in (
                "recall_at_100_precision", "threshold_at_100_precision", "average_precision", "top1_precision",
                "queries", "revisiting_queries")}
            if k == "fourier":
                c["at_loop_closure_min_similarity"] = at_threshold(**pooled(runs, v, k, clean), threshold=loop_threshold)
            for n in set(runs) & set(ALIASING):
                scores = np.asarray(runs[n]["queries"][v][k]["score"])
                t = c["threshold_at_100_precision"]
                res["aliasing"][v].setdefault(k, {})[n] = {
                    "max_score": round(float(scores.max()), 4),
                    "above_clean_100_precision_threshold": None if t is None else round(float(np.mean(scores >= t)), 4)}
            res["per_sequence"][v][k] = {}
            for n in runs:
                c1 = pr_curve(**pooled(runs, v, k, [n]))
                res["per_sequence"][v][k][n] = {f: c1[f] for f in ("recall_at_100_precision", "average_precision",
                                                                    "top1_precision", "queries", "revisiting_queries")}
                res["per_sequence"][v][k][n]["max_score"] = round(max(runs[n]["queries"][v][k]["score"]), 4)
    for k in KINDS:
        h = {g: sum((r["heading"][k][g] for r in runs.values()), []) for g in ("quarter", "arbitrary",
                                                                                "beats_other_places")}
        res["heading"][k] = {f"{g}_yaw_similarity": {"mean": round(float(np.mean(h[g])), 4),
                                                     "min": round(float(np.min(h[g])), 4), "n": len(h[g])}
                             for g in ("quarter", "arbitrary")}
        res["heading"][k]["rolled_beats_every_other_place"] = round(float(np.mean(h["beats_other_places"])), 4)
        res["ms_per_descriptor"][k] = {c: round(1e3 * float(np.mean(desc.seconds[k][c])), 3) for c in ("wall", "cpu")}
        res["bytes_per_keyframe"][k] = round(float(np.mean(sum((r["bytes"][k] for r in runs.values()), []))), 1)
        res["query"][k] = query_seconds(k, [r["dbs"] for r in runs.values()], [r["descs"] for r in runs.values()])
    res["ms_per_descriptor"]["bow_over_fourier"] = {c: round(res["ms_per_descriptor"]["bow"][c]
                                                             / res["ms_per_descriptor"]["fourier"][c], 2)
                                                    for c in ("wall", "cpu")}
    res["bytes_per_keyframe"]["bow_vocabulary_file"] = desc.vocabulary_bytes
    res["query"][HYBRID] = {"cpu_ms_sequence_database": round(1e3 * float(np.mean(
        sum((r["hybrid_cpu_s"] for r in runs.values()), []))), 3), "candidates": LoopConfig().candidates}
    return res


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(6 * len(results), 4.8), squeeze=False)
    for ax, (size, res) in zip(axes[0], results.items()):
        for k, label, colour in (("fourier", "Fourier", "tab:blue"), ("bow", "BoW", "tab:orange"),
                                 (HYBRID, "Fourier top-3, BoW re-rank", "tab:green")):
            for v, style in zip(VARIANTS, ("-", "--")):
                c = res["pooled"][v][k]
                ax.plot(c["recall"], c["precision"], style, color=colour,
                        label=f"{label}, {v.replace('_', ' ')} (AP {c['average_precision']:.2f}, "
                              f"R@P100 {c['recall_at_100_precision']:.2f})")
        c = res["pooled"]["as_rendered"]["bow"]
        ax.set(title=f"{size}: top-1 of {c['queries']} queries ({c['revisiting_queries']} revisit)",
               xlabel="recall", ylabel="precision", xlim=(0, 1), ylim=(0, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(loc="lower left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=Path("/tmp/omnivo_place"))
    p.add_argument("--sizes", nargs="+", default=["256x128", "512x256"])
    p.add_argument("--every", type=int, default=5)
    p.add_argument("--sequences", nargs="+", default=list(NAMES), choices=list(LOOP_SEQUENCES))
    p.add_argument("--vocabulary", type=Path, default=bow.VOCABULARY_FILE,
                   help="BoW vocabulary (default: the committed one)")
    p.add_argument("--out", type=Path, default=OUT, help="JSON written (and the PNG beside it)")
    args = p.parse_args(argv)
    results = {}
    for size in args.sizes:
        desc, rng = Descriptors(args.vocabulary), np.random.default_rng(SEED)
        runs = {name: evaluate_sequence(render(args.root, size, name), args.every, desc, rng) for name in args.sequences}
        results[size] = summarise(runs, desc)
        results[size]["top1"] = {v: {k: {n: {f: r["queries"][v][k][f] for f in ("query", "match", "distance_m", "score")}
                                         for n, r in runs.items()} for k in QUERY_KINDS} for v in VARIANTS}
    doc = {"command": "python tools/place_recognition_figures.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "every": args.every, "gap_frames": GAP_FRAMES, "revisit_radius_m": REVISIT_RADIUS_M,
           "sequences": {n: " ".join(LOOP_SEQUENCES[n]) for n in args.sequences},
           "bow": {"config": bow.BowConfig().__dict__, "vocabulary": args.vocabulary.name,
                   "words": len(bow.Vocabulary.load(args.vocabulary))}, "results": results}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc) + "\n")
    plot(results, args.out.with_suffix(".png"))
    for size, r in results.items():
        print(f"== {size}")
        for v in VARIANTS:
            for k in QUERY_KINDS:
                c = r["pooled"][v][k]
                print(f"{v:11s} {k:8s} R@P100 {c['recall_at_100_precision']:.3f} (threshold "
                      f"{c['threshold_at_100_precision']})  AP {c['average_precision']:.3f}  top-1 {c['top1_precision']}"
                      f"  wrong top-1 distance {c['wrong_top1_distance_m']}  without near misses "
                      f"{r['pooled_without_near_misses'][v][k]}"
                      f"  aliasing {r['aliasing'][v].get(k)}  with aliasing: AP "
                      f"{r['pooled_with_aliasing'][v][k]['average_precision']:.3f}")
            print(f"   fourier at the loop threshold: {r['pooled'][v]['fourier']['at_loop_closure_min_similarity']}")
        for k in KINDS:
            print(f"{k:8s} heading {r['heading'][k]}\n   ms/descriptor {r['ms_per_descriptor'][k]}  bytes/keyframe "
                  f"{r['bytes_per_keyframe'][k]}  query {r['query'][k]}")
        print(f"BoW / Fourier time per descriptor: {r['ms_per_descriptor']['bow_over_fourier']}; "
              f"{HYBRID} query {r['query'][HYBRID]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
