#!/usr/bin/env python3
"""Leave-one-dataset-out tuning of the fusion weights (docs/tuning.md, "Leave one dataset out").

For Gardens Point (day_left -> day_right), Corridor (ref -> query) and Nordland 64x32 (summer ->
winter, 128x64 working size, no BoW), it builds the database map with mapbuild, and runs maptune
(calibrated decision, F1 objective, a small genetic search, n_q 3..10) on each query walk,
saving the walk's best matches. For each held-out dataset H, the weights tuned on the two other
datasets are max-normalised and averaged per channel (a channel the held-out map lacks is
dropped); H's saved walk is then evaluated (maptune --evaluate-params --load-matches) with those
weights at the stored n_q 10, v 0.4/2.5 and confidence threshold 0.97 (the default), beside the stored
defaults (the paper's Table 3 weights) and the variants below. Two channel sets:
  default  gist/color, ldb/color, bow/color (Nordland: gist, ldb): mapbuild's default set
  cnn      the same plus cnn/color (the shipped network), stored weight 1.422; rows also for
           cnn/color alone and the stored weights without cnn/color
Ungated (the walks carry no GNSS here), tolerance 5 frames. Prints one row per held-out dataset
and parameter set; --json writes them; --work keeps maps and matches (reused when present).
Usage: lodo_tune.py TOOLS_DIR DATASETS_DIR [--work DIR] [--json OUT] [--sets default,cnn]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

DATASETS = {  # name: folder, database list, query list, ground truth, extra mapbuild options
    "gp": ("gardens_point", "day_left.txt", "day_right.txt", "gt_same_index.csv", []),
    "co": ("corridor", "ref.txt", "query.txt", "gt_vprbench_pm2.csv", []),
    "no": ("nordland_64x32", "summer.txt", "winter.txt", "gt_same_index.csv",
           ["--image-size", "128x64", "--gist-internal-width", "128", "--gist-internal-height",
            "64"]),
}
CHANNELS = {"default": {"gp": ["bow/color", "gist/color", "ldb/color"],
                        "co": ["bow/color", "gist/color", "ldb/color"],
                        "no": ["gist/color", "ldb/color"]}}
CHANNELS["cnn"] = {d: sorted(c + ["cnn/color"]) for d, c in CHANNELS["default"].items()}
GA = ["--population", "40", "--generations", "10", "--restarts", "2", "--elite", "4", "--seed",
      "1", "--n-q-range", "3:10", "--threads", "2", "--tolerance", "5"]


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw).stdout


def abs_list(root, name, out):
    with open(os.path.join(root, name)) as f, open(out, "w") as o:
        for line in f:
            if line.strip() and not line.startswith("#"):
                o.write(os.path.join(root, line.strip()) + "\n")


def normalised(weights):
    m = max(weights.values())
    return {k: v / m for k, v in weights.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("tools")
    ap.add_argument("datasets")
    ap.add_argument("--work")
    ap.add_argument("--json")
    ap.add_argument("--sets", default="default,cnn")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="lodo_")
    os.makedirs(work, exist_ok=True)
    tool = lambda n: os.path.join(a.tools, n)
    rows = []
    for cs in a.sets.split(","):
        tuned, stored = {}, {}
        for d, (folder, dbl, ql, gt, extra) in DATASETS.items():
            root = os.path.join(a.datasets, folder)
            db, q = f"{work}/{d}_db.txt", f"{work}/{d}_q.txt"
            abs_list(root, dbl, db)
            abs_list(root, ql, q)
            mp = f"{work}/{d}_{cs}.h5"
            ch = ",".join(CHANNELS[cs][d])
            if not os.path.exists(mp):
                run([tool("mapbuild"), "--traversal", db, "-o", mp, "--channels", ch, "--threads",
                     "2", "-q", *extra])
            summary = f"{work}/{d}_{cs}_summary.json"
            if not os.path.exists(summary):
                out = run([tool("maptune"), "--map", mp, "--query", q, "--ground-truth",
                           os.path.join(root, gt), *GA, "--save-matches",
                           f"{work}/{d}_{cs}_m.json", "-q"])
                with open(summary, "w") as f:
                    f.write(out)
            s = json.load(open(summary))
            tuned[d] = normalised(s["params"]["weights"])
            stored[d] = s["map"]["stored_params"]["weights"]
        # The weights of all three datasets (the candidate defaults; no held-out figure).
        every = {}
        for c in sorted({c for d in DATASETS for c in CHANNELS[cs][d]}):
            vals = [tuned[d][c] for d in DATASETS if c in tuned[d]]
            every[c] = sum(vals) / len(vals)
        every = normalised(every)
        print(f"{cs:7} all three datasets: " +
              " ".join(f"{c}={v:.3f}" for c, v in sorted(every.items())), flush=True)
        rows.append({"channels": cs, "held_out": None, "label": "all three", "weights": every})
        for h in DATASETS:
            train = [d for d in DATASETS if d != h]
            lodo = {}
            for c in CHANNELS[cs][h]:
                vals = [tuned[d][c] for d in train if c in tuned[d]]
                lodo[c] = sum(vals) / len(vals)
            sets = [("stored defaults", None), ("LODO tuned", lodo),
                    ("own tuned (optimistic)", tuned[h])]
            if cs == "cnn":
                sets.insert(1, ("stored without cnn",
                                {c: (0.0 if c == "cnn/color" else stored[h][c])
                                 for c in CHANNELS[cs][h]}))
                sets.insert(2, ("cnn/color alone",
                                {c: (1.0 if c == "cnn/color" else 0.0) for c in CHANNELS[cs][h]}))
            for k, (label, weights) in enumerate(sets):
                pf = f"{work}/{h}_{cs}_set{k}.json"
                with open(pf, "w") as f:
                    json.dump({"format": "mpr-matcher-params", "version": 1,
                               "weights": weights or stored[h], "n_q": 10, "v_min": 0.4,
                               "v_max": 2.5, "confidence_threshold": 0.97}, f)
                out = run([tool("maptune"), "--map", f"{work}/{h}_{cs}.h5", "--channels",
                           ",".join(CHANNELS[cs][h]), "--evaluate-params", pf, "--load-matches",
                           f"{work}/{h}_{cs}_m.json", "--tolerance", "5", "-q"])
                r = [x for x in json.loads(out)["evaluation"]["results"]
                     if x["label"] == "params file"][0]
                m = r["at_threshold"]
                err = m["mean_localization_error_frames"]
                ws = " ".join(f"{c.split('/')[0]}={v:.2f}"
                              for c, v in sorted((weights or stored[h]).items()))
                print(f"{cs:7} {h:3} {label:24} P {m['precision']:.3f} inR {m['inmap_recall']:.3f} "
                      f"F1 {m['f1']:.3f} maxF1 {r['max_f1']:.3f} AUC {r['average_precision']:.3f} "
                      f"R@P100 {r['recall_at_full_precision']:.3f} "
                      f"err {'-' if err is None else f'{err:.1f}'}  {ws}", flush=True)
                rows.append({"channels": cs, "held_out": h, "label": label,
                             "weights": weights or stored[h], "result": r})
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
