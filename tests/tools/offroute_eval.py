#!/usr/bin/env python3
"""Off-route evaluation recipe: a map of PART of a database traversal, queried with the WHOLE
other traversal, so that some queries are honestly not in the map (the walker leaves the
mapped part, detours through a gap, or joins late).

Recipes (database frames kept, by index of the database list):
  half  frames [0, n/2): the walker leaves the map at the middle
  gap   frames [0, 0.35n) and [0.65n, n) as two segments: a detour through the gap
  last  frames [n/2, n): the walker joins the map at the middle
Ground truth: query i (same index convention as the dataset: query i shows database place i)
accepts the kept map frames within the tolerance of place i; no kept frame = "not in map".

For each dataset and recipe it builds the map with mapbuild, runs mapmatch --ground-truth
--json with every decision asked for, and prints one row per run; --json writes them all.
Usage: offroute_eval.py TOOLS_DIR DATASETS_DIR [--datasets gardens_point,corridor]
       [--decisions calibrated,paper] [--json OUT] [--work DIR] [--reuse-maps]
       [--mapmatch-arg=ARG ...] [--channels LIST]
--work keeps the maps, query lists and ground truths (<work>/<dataset>_<recipe>.h5, _q.txt,
_gt.csv: also the training walks of `maptune`); --reuse-maps skips building a map that is
already there; --mapmatch-arg passes one more argument to every mapmatch run (repeatable, e.g.
--mapmatch-arg=--params --mapmatch-arg=tuned.json).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

# Dataset descriptions: database list, query list, tolerance (the datasets' own conventions,
# datasets/README.md), channels.
DATASETS = {
    "gardens_point": ("gardens_point", "day_left.txt", "day_right.txt", 5,
                      "gist/color,ldb/color,bow/color"),
    "corridor": ("corridor", "ref.txt", "query.txt", 2, "gist/color,ldb/color,bow/color"),
}


def read_list(path):
    base = os.path.dirname(os.path.abspath(path))
    with open(path) as f:
        return [os.path.join(base, l.strip()) for l in f if l.strip() and not l.startswith("#")]


def parts(recipe, n):
    if recipe == "half":
        return [(0, n // 2)]
    if recipe == "last":
        return [(n // 2, n)]
    if recipe == "gap":
        return [(0, int(0.35 * n)), (int(0.65 * n), n)]
    raise ValueError(recipe)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("tools")
    ap.add_argument("datasets")
    ap.add_argument("--datasets", dest="names", default="gardens_point,corridor")
    ap.add_argument("--recipes", default="half,gap,last")
    ap.add_argument("--decisions", default="calibrated,paper")
    ap.add_argument("--json")
    ap.add_argument("--work")
    ap.add_argument("--reuse-maps", action="store_true")
    ap.add_argument("--channels", help="channels of every map (default: the dataset's)")
    ap.add_argument("--mapmatch-arg", action="append", default=[])
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="offroute_")
    os.makedirs(work, exist_ok=True)
    rows = []
    print(f"{'dataset':14} {'recipe':6} {'decision':10} {'off':>4} {'FA rate':>8} {'inP':>6} "
          f"{'inR':>6} {'R@1':>6} {'R@5':>6} {'R@10':>6} {'litAP':>6} {'R@100P':>6} "
          f"{'paperP':>6} {'paperR':>6} leave->NIM  rejoin->ok")
    for name in a.names.split(","):
        folder, dbl, ql, tol, channels = DATASETS[name]
        channels = a.channels or channels
        root = os.path.join(a.datasets, folder)
        db = read_list(os.path.join(root, dbl))
        q = read_list(os.path.join(root, ql))
        for recipe in a.recipes.split(","):
            kept = parts(recipe, len(db))
            prefix = os.path.join(work, f"{name}_{recipe}")
            mapping = {}  # database place -> map frame index
            trav = []
            for s, (lo, hi) in enumerate(kept):
                p = f"{prefix}_db{s}.txt"
                with open(p, "w") as f:
                    for i in range(lo, hi):
                        mapping[i] = len(mapping)
                        f.write(db[i] + "\n")
                trav += ["--traversal", p]
            with open(prefix + "_q.txt", "w") as f:
                f.write("".join(x + "\n" for x in q))
            with open(prefix + "_gt.csv", "w") as f:
                f.write("# derived: map of part of the database traversal; empty = not in map\n")
                for i in range(len(q)):
                    acc = sorted(mapping[j] for j in range(i - tol, i + tol + 1) if j in mapping)
                    f.write(f"{i}," + " ".join(map(str, acc)) + "\n")
            mp = prefix + ".h5"
            if not (a.reuse_maps and os.path.exists(mp)):
                subprocess.run([os.path.join(a.tools, "mapbuild"), *trav, "-o", mp,
                                "--channels", channels], check=True,
                               stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            for decision in a.decisions.split(","):
                # The ground truth already widens by the tolerance: evaluate at tolerance 0.
                out = subprocess.run([os.path.join(a.tools, "mapmatch"), "--map", mp, "--query",
                                      prefix + "_q.txt", "--ground-truth", prefix + "_gt.csv",
                                      "--tolerance", "0", "--decision", decision, "--json",
                                      *a.mapmatch_arg],
                                     check=True, capture_output=True, text=True).stdout
                e = json.loads(out)
                e.update(dataset=name, recipe=recipe, decision=decision)
                rows.append(e)
                lit = e["literature"]

                def f(v):
                    return "   -  " if v is None else f"{v:6.3f}"
                delays = lambda k: ",".join(str(d["frames"]) + ("+" if d["censored"] else "")
                                            for d in e[k]) or "-"
                print(f"{name:14} {recipe:6} {decision:10} {e['num_not_in_map']:4d} "
                      f"{f(e['false_alarm_rate']):>8} {f(e['inmap_precision'])} "
                      f"{f(e['inmap_recall'])} {f(lit['recall_at'].get('1'))} "
                      f"{f(lit['recall_at'].get('5'))} {f(lit['recall_at'].get('10'))} "
                      f"{f(lit['average_precision'])} {f(lit['recall_at_100p'])} "
                      f"{f(e['precision'])} {f(e['recall'])} {delays('frames_to_not_in_map'):11} "
                      f"{delays('frames_to_relocalise')}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
