#!/usr/bin/env python3
"""Off-route evaluation recipe: a map of PART of a database traversal, queried with the WHOLE
other traversal, so that some queries are honestly not in the map (the walker leaves the
mapped part, detours through a gap, or joins late).

Recipes (database frames kept, by index of the database list):
  half  frames [0, n/2): the walker leaves the map at the middle
  gap   frames [0, 0.35n) and [0.65n, n) as two segments: a detour through the gap
  last  frames [n/2, n): the walker joins the map at the middle
  twice  (datasets with GNSS, as for beside) frames [0, n/2) twice, as two segments: the
        survey with its fixes and a derived night survey of it (seeded low-light model,
        mapimport --derive-night) whose fixes get seeded noise as a second pass would (sigma as
        for the queries below): a map that shows every place twice, as two surveys of one
        route or overlapping merged maps do; queries without fixes (the visual evidence alone
        decides); the ground truth accepts the place's frames in both segments
  twice_gated  the same map, queried with fixes (nordland: its noisy real fixes; a derived
        track: the walk along it with the beside recipe's noise): every gate on the mapped
        half holds frames of both surveys
  twice_beside  the same map, queried as in the beside recipe: the off-route half walks back
        8 m beside the mapped half, so its gates hold frames of both surveys and only the
        visual evidence can refuse it
  loop  (datasets with GNSS, as for beside) frames [0, n/2) with fixes, then a derived dusk
        revisit of frames [0, 0.15n) (seeded low-light model at exposure 0.5, mapimport
        --derive-night) at the same places (fixes with seeded noise, as for twice), AS ONE
        SEGMENT: a circuit that comes back through its start, recorded as one walk; queries
        without fixes; the ground truth accepts both passes of a place
  leave_mid  (datasets without GNSS) frames [0, n/2), queried with queries [0, n/4) and then
        [5n/8, n): the walker leaves the route at a quarter of it while the map goes on for
        another quarter (it turns off into unmapped streets), so the window's last in-map
        votes line up with map places ahead of a walker who is no longer there
  stand_off  (datasets without GNSS) frames [0, n/2), queried with queries [0, 5n/8], the
        walker then standing still at place 5n/8 (off the map) for 20 queries (the same
        picture again; derived), then walking on to the end
  alternate  (datasets without GNSS) frames [0, n/2), queried with stretches of 5-15 queries
        (seeded) taken in turn from the mapped half, in order, and from the unmapped half: a
        walker who keeps leaving the route and coming back
  back  (datasets without GNSS) frames [0, n/2), queried with the whole other traversal in
        reverse order: the route walked the other way, first the unmapped half, then the
        mapped one from its end to its start (the calibrated decision refuses a window that
        goes against the map's direction: its figure is the wrong reports, not the recall)
  beside  (datasets with GNSS: nordland's real fixes, or a derived track: gardens_point)
        frames [0, n/2) with fixes, the walker with a GNSS receiver: queries [0, n/2) at their
        own places, then queries [n/2, n) walk back along a parallel path 8 m beside the mapped
        half (fix of query i = the fix of query n-1-i, moved 8 m east; derived): every
        off-route query with a fix has map frames inside its gate, so only the visual evidence
        can refuse it
--night-queries replaces the query traversal by its derived night (seeded low-light model,
mapimport --derive-night, seed 20261225) in every recipe: a map surveyed by day, walked at night
(derived; no real night traversal is available here).
Ground truth: query i (same index convention as the dataset: query i shows database place i)
accepts the kept map frames within the tolerance of place i; no kept frame = "not in map".

For each dataset and recipe it builds the map with mapbuild, runs mapmatch --ground-truth
--json with every decision asked for, and prints one row per run; --json writes them all.
Then, per calibrated run, the consensus scores (the decision's evidence) of the off-route
queries (max, 90%) and of the in-map queries whose winner is right (15%, median): set beside
the null's bar (mapmatch --map MAP --null-summary), they show how far the map's own null is
from the real off-route walk.
With GNSS (nordland: the train's real GPS; the query side gets seeded Gaussian noise, derived,
sized as in tools/eval_datasets.json from the largest median cross-pass distance of
gnss_tracks/summary.json) the gate decides first: an off-route query far from the mapped part
gets an empty gate ("no_candidates"), one whose gate still holds map frames (near the end of
the mapped part) must be refused from the visual evidence. The "gate" column counts the
not-in-map queries by outcome: empty gate / refused visually / reported (a false alarm), and
how many of them had a non-empty gate.
The hindR column is the in-map recall of this walk's best threshold chosen with hindsight (its
own ground truth) under the goals, false-alarm rate <= 0.02 and in-map precision >= 0.98
(mapmatch's "hindsight" figure): the most any fixed threshold on that decision's score could
give on this walk, so inR against hindR is what the default threshold costs, and hindR against
R@1 what the score's ranking costs.
Usage: offroute_eval.py TOOLS_DIR DATASETS_DIR [--datasets gardens_point,corridor]
       [--decisions calibrated,paper] [--json OUT] [--work DIR] [--reuse-maps]
       [--mapmatch-arg=ARG ...] [--channels LIST] [--swap]
--work keeps the maps, query lists and ground truths (<work>/<dataset>_<recipe>.h5, _q.txt,
_gt.csv: also the training walks of `maptune`); --reuse-maps skips building a map that is
already there; --mapmatch-arg passes one more argument to every mapmatch run (repeatable, e.g.
--mapmatch-arg=--params --mapmatch-arg=tuned.json).
"""
import argparse
import json
import math
import csv
import io
import os
import random
import subprocess
import sys
import tempfile

# Dataset descriptions: database list, query list, tolerance (the datasets' own conventions,
# datasets/README.md), channels, extra mapbuild options, GNSS (database CSV, query CSV, gate
# radius m, frame interval s) or None.
DATASETS = {
    "gardens_point": ("gardens_point", "day_left.txt", "day_right.txt", 5,
                      "gist/color,ldb/color,bow/color", [], None),
    "corridor": ("corridor", "ref.txt", "query.txt", 2, "gist/color,ldb/color,bow/color", [],
                 None),
    # 64x32 frames: whole-image channels at a 128x64 working size, as in eval_datasets.json.
    "nordland": ("nordland_64x32", "summer.txt", "winter.txt", 1, "gist/color,ldb/color",
                 ["--image-size", "128x64", "--gist-internal-width", "128",
                  "--gist-internal-height", "64"],
                 ("gps_summer.csv", "gps_winter.csv", 500.0, 10.0)),
}


# Derived GNSS for the "beside" recipe (as tools/eval_datasets.json derives it for mapeval
# matcher): a real walking track laid along the traversal at walking speed, frame interval s,
# gate radius m.
DERIVED_GNSS = {
    "gardens_point": ("gnss_tracks/fit_garmin_fenix2_run_lake_loops/track.csv", 1.4, 2.0, 15.0),
}
BESIDE_OFFSET_M = 8.0


def night_args(work, name, exposure=None):
    """mapimport arguments of the "twice" recipe's derived night survey (seeded); with an
    exposure, the "loop" recipe's dusk revisit."""
    if exposure is None:
        return ["--derive-night", "--derived-images-dir",
                os.path.join(work, f"{name}_night_images"), "--night-seed", "20261223"]
    return ["--derive-night", "--derived-images-dir", os.path.join(work, f"{name}_dusk_images"),
            "--night-seed", "20261223", "--night-exposure", str(exposure)]


def night_query_list(tools, images, work, name, reuse):
    """The derived night (seeded low-light model, mapimport --derive-night) of the image list
    `images`, as a list file of absolute paths in the same order; kept with --reuse-maps."""
    out = os.path.join(work, f"{name}_q_night.txt")
    if reuse and os.path.exists(out):
        return out
    manifest = os.path.join(work, f"{name}_q_night_manifest.csv")
    subprocess.run([os.path.join(tools, "mapimport"), "--images", images, "-o", manifest,
                    "--derive-night", "--derived-images-dir",
                    os.path.join(work, f"{name}_q_night_images"), "--night-seed", "20261225"],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    head, rows = read_manifest(manifest)
    color = head[-1].strip().split(",").index("color")
    base = os.path.dirname(os.path.abspath(manifest))
    with open(out + ".tmp", "w") as f:
        f.write("# derived: night appearance of " + images + " (mapimport --derive-night, "
                "seed 20261225)\n")
        for r in rows:
            f.write(os.path.join(base, next(csv.reader([r]))[color]) + "\n")
    os.replace(out + ".tmp", out)
    return out


def as_revisit(head, row, index, time_shift_s, out_head):
    """A manifest row of the dusk revisit (header `head`), continuing the walk in one segment
    (header `out_head`: its columns, the others dropped): its own frame id and a time after
    the first pass's."""
    cols = [c.strip() for c in out_head[-1].split(",")]
    vals = next(csv.reader([row]))
    rec = dict(zip([c.strip() for c in head[-1].split(",")], vals))
    rec["frame_id"] = f"revisit_{index:05d}"
    if rec.get("timestamp_s"):
        rec["timestamp_s"] = f"{float(rec['timestamp_s']) + time_shift_s:.3f}"
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow([rec[c] for c in cols])
    return out.getvalue()


def derived_manifest(tools, images, track, speed, interval, out, noise_m=None, seed=0,
                     extra=()):
    """Imports an image list with a real track laid along it (and seeded noise)."""
    cmd = [os.path.join(tools, "mapimport"), "--images", images, "--derive-gnss-track", track,
           "--derive-speed-mps", str(speed), "--frame-interval-s", str(interval), "-o", out,
           *extra]
    if noise_m is not None:
        cmd += ["--gnss-noise-m", f"{noise_m:.3f}", "--noise-seed", str(seed),
                "--noise-correlation-s", "60"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def derived_database(tools, datasets, name, images, work, recipe):
    """The database with a real track laid along it (DERIVED_GNSS): (track, speed, interval,
    radius, manifest head, manifest rows)."""
    track, speed, interval, radius = DERIVED_GNSS[name]
    track = os.path.join(datasets, track)
    db_manifest = os.path.join(work, f"{name}_{recipe}_db_manifest.csv")
    derived_manifest(tools, images, track, speed, interval, db_manifest)
    return (track, speed, interval, radius) + read_manifest(db_manifest)


def write_beside(manifest, out):
    """Writes `manifest` with the beside recipe's fixes (beside_rows) to `out`; returns out."""
    head, rows = read_manifest(manifest)
    with open(out, "w") as f:
        f.write("".join(head) + "".join(beside_rows(head, rows)))
    return out


def beside_rows(head, rows):
    """Query rows of the "beside" recipe: the second half walks back 8 m east of the first."""
    cols = [l for l in head if not l.startswith("#")][0].strip().split(",")
    ilat, ilon = cols.index("lat_deg"), cols.index("lon_deg")
    n = len(rows)
    out = []
    for i, r in enumerate(rows):
        f = r.rstrip("\n").split(",")
        if i >= n // 2:
            src = rows[n - 1 - i].rstrip("\n").split(",")
            if not src[ilat]:  # that frame had no fix: neither has this one
                f[ilat] = f[ilon] = ""
            else:
                lat = float(src[ilat])
                lon = float(src[ilon]) + BESIDE_OFFSET_M / (111320.0 * math.cos(math.radians(lat)))
                f[ilat], f[ilon] = f"{lat:.8f}", f"{lon:.8f}"
        out.append(",".join(f) + "\n")
    return out


def query_noise_sigma_m(datasets):
    """Per-axis sigma of the query-side noise: the largest median cross-pass distance of the real
    receivers (gnss_tracks/summary.json) as a Rayleigh median of a two-pass difference."""
    with open(os.path.join(datasets, "gnss_tracks", "summary.json")) as f:
        median = max(t["median_cross_pass_dist_m"] for t in json.load(f))
    return median / (math.sqrt(2.0) * math.sqrt(2.0 * math.log(2.0)))


def write_noisy_gnss(src, dst, sigma_m, seed):
    """Copies a frame_file,lat_deg,lon_deg CSV adding seeded N(0, sigma_m) metres per axis."""
    rng = random.Random(seed)
    with open(src) as f, open(dst, "w") as out:
        out.write("# derived: real fixes plus seeded Gaussian noise, sigma %.2f m per axis\n" %
                  sigma_m)
        for n, line in enumerate(f):
            if n == 0 or not line.strip() or line.startswith("#"):
                out.write(line)
                continue
            name, lat, lon = line.strip().split(",")[:3]
            lat, lon = float(lat), float(lon)
            lat += rng.gauss(0, sigma_m) / 111320.0
            lon += rng.gauss(0, sigma_m) / (111320.0 * math.cos(math.radians(lat)))
            out.write(f"{name},{lat:.7f},{lon:.7f}\n")


def import_manifest(tools, images, gnss_csv, interval_s, out, extra=()):
    subprocess.run([os.path.join(tools, "mapimport"), "--images", images, "--gnss", gnss_csv,
                    "--frame-interval-s", str(interval_s), "-o", out, *extra], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def read_manifest(path):
    """(header lines, frame rows) of a traversal manifest."""
    with open(path) as f:
        lines = f.readlines()
    head = [l for l in lines if l.startswith("#")]
    body = [l for l in lines if not l.startswith("#")]
    return head + body[:1], body[1:]


def read_list(path):
    base = os.path.dirname(os.path.abspath(path))
    with open(path) as f:
        return [os.path.join(base, l.strip()) for l in f if l.strip() and not l.startswith("#")]


def parts(recipe, n):
    if recipe == "half":
        return [(0, n // 2)]
    if recipe == "last":
        return [(n // 2, n)]
    if recipe in ("beside", "leave_mid", "stand_off", "alternate", "back"):
        return [(0, n // 2)]
    if recipe in ("twice", "twice_gated", "twice_beside"):
        return [(0, n // 2), (0, n // 2)]
    if recipe == "loop":  # One segment: the first half, then its first 15% again.
        return [(0, n // 2), (0, int(0.15 * n))]
    if recipe == "gap":
        return [(0, int(0.35 * n)), (int(0.65 * n), n)]
    raise ValueError(recipe)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("tools")
    ap.add_argument("datasets")
    ap.add_argument("--datasets", dest="names", default="gardens_point,corridor")
    ap.add_argument("--recipes",
                    default="half,gap,last,leave_mid,stand_off,alternate,back,beside,twice,"
                            "twice_gated,twice_beside,loop")
    ap.add_argument("--decisions", default="calibrated,paper")
    ap.add_argument("--json")
    ap.add_argument("--work")
    ap.add_argument("--reuse-maps", action="store_true")
    ap.add_argument("--channels", help="channels of every map (default: the dataset's)")
    ap.add_argument("--mapmatch-arg", action="append", default=[])
    ap.add_argument("--swap", action="store_true",
                    help="map from the query traversal, queried with the database one (the "
                         "same place convention both ways): conditions the constants were "
                         "not chosen on")
    ap.add_argument("--night-queries", action="store_true",
                    help="query with the derived night of the query traversal (mapimport "
                         "--derive-night, seeded; derived): a day map walked at night, on top "
                         "of every recipe, a condition the constants were not chosen on")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="offroute_")
    os.makedirs(work, exist_ok=True)
    rows = []
    print(f"{'dataset':14} {'recipe':6} {'decision':10} {'off':>4} {'FA rate':>8} {'inP':>6} "
          f"{'inR':>6} {'hindR':>6} {'R@1':>6} {'R@5':>6} {'R@10':>6} {'litAP':>6} {'R@100P':>6} "
          f"{'paperP':>6} {'paperR':>6} {'gate e/v/r (near)':17} leave->NIM  rejoin->ok")
    for name in a.names.split(","):
        folder, dbl, ql, tol, channels, build_args, gnss = DATASETS[name]
        if a.swap:
            dbl, ql = ql, dbl
            gnss = (gnss[1], gnss[0], gnss[2], gnss[3]) if gnss else None
        channels = a.channels or channels
        root = os.path.join(a.datasets, folder)
        db = read_list(os.path.join(root, dbl))
        query_list = os.path.join(root, ql)
        if a.night_queries:
            # The whole query traversal at night (derived once per dataset, seeded), as a list
            # of absolute paths that stands for the query list below.
            query_list = night_query_list(a.tools, query_list, work, name, a.reuse_maps)
        q = read_list(query_list)
        query_input = None
        if gnss:
            # Manifests with fixes: the whole database (split below) and the noisy query.
            db_csv, q_csv, radius, interval = gnss
            db_manifest = os.path.join(work, f"{name}_db_manifest.csv")
            import_manifest(a.tools, os.path.join(root, dbl), os.path.join(root, db_csv),
                            interval, db_manifest)
            db_head, db_rows = read_manifest(db_manifest)
            assert len(db_rows) == len(db), db_manifest
            noisy = os.path.join(work, f"{name}_q_gnss_noisy.csv")
            write_noisy_gnss(os.path.join(root, q_csv), noisy, query_noise_sigma_m(a.datasets),
                             seed=20261217)
            query_input = os.path.join(work, f"{name}_q_manifest.csv")
            import_manifest(a.tools, query_list, noisy, interval, query_input)
        base_gnss, base_query = gnss, query_input
        for recipe in a.recipes.split(","):
            gnss, query_input = base_gnss, base_query
            if recipe == "beside" and gnss:
                # Real fixes (the database's; the query's with their noise): the second half of
                # the query walk takes the first half's fixes, reversed and moved 8 m east.
                query_input = write_beside(base_query,
                                           os.path.join(work, f"{name}_beside_q_manifest.csv"))
            elif recipe in ("twice", "twice_gated", "twice_beside", "loop"):
                # The first half with fixes, and a derived night survey of it whose fixes are
                # a second pass's (seeded noise); queries without fixes (twice), with them
                # (twice_gated) or as the beside walker (twice_beside).
                night_manifest = os.path.join(work, f"{name}_{'loop_dusk' if recipe == 'loop' else 'twice_night'}_manifest.csv")
                night = night_args(work, name, 0.5 if recipe == "loop" else None)
                sigma = query_noise_sigma_m(a.datasets)
                if gnss:
                    noisy_db = os.path.join(work, f"{name}_twice_night_gnss.csv")
                    write_noisy_gnss(os.path.join(root, gnss[0]), noisy_db, sigma, seed=20261223)
                    import_manifest(a.tools, os.path.join(root, dbl), noisy_db, gnss[3],
                                    night_manifest, night)
                elif name in DERIVED_GNSS:
                    track, speed, interval, radius, db_head, db_rows = derived_database(
                        a.tools, a.datasets, name, os.path.join(root, dbl), work, recipe)
                    derived_manifest(a.tools, os.path.join(root, dbl), track, speed, interval,
                                     night_manifest, noise_m=sigma, seed=20261223,
                                     extra=night)
                    gnss = (None, None, radius, interval)
                else:
                    print(f"{name:14} {recipe:6} (no GNSS for this dataset)")
                    continue
                night_head, night_rows = read_manifest(night_manifest)
                assert len(night_rows) == len(db), night_manifest
                if recipe in ("twice", "loop"):
                    query_input = os.path.join(work, f"{name}_{recipe}_q.txt")  # no fixes
                    with open(query_input, "w") as f:
                        f.write("".join(x + "\n" for x in q))
                elif not base_gnss:  # The walk along the derived track, with noisy fixes.
                    query_input = os.path.join(work, f"{name}_{recipe}_q.csv")
                    derived_manifest(a.tools, query_list, track, speed, interval,
                                     query_input, noise_m=sigma, seed=20261218)
                if recipe == "twice_beside":  # The second half walks back beside the first.
                    query_input = write_beside(
                        query_input, os.path.join(work, f"{name}_twice_beside_q_manifest.csv"))
            elif recipe == "beside":
                if name not in DERIVED_GNSS:
                    print(f"{name:14} {recipe:6} (no GNSS for this dataset)")
                    continue
                track, speed, interval, radius, db_head, db_rows = derived_database(
                    a.tools, a.datasets, name, os.path.join(root, dbl), work, recipe)
                q_manifest = os.path.join(work, f"{name}_beside_q_derived.csv")
                derived_manifest(a.tools, query_list, track, speed, interval,
                                 q_manifest, noise_m=query_noise_sigma_m(a.datasets), seed=20261218)
                query_input = write_beside(q_manifest,
                                           os.path.join(work, f"{name}_beside_q_manifest.csv"))
                gnss = (None, None, radius, interval)
            kept = parts(recipe, len(db))
            prefix = os.path.join(work, f"{name}_{recipe}")
            mapping = {}  # database place -> its map frame indices
            trav = []
            frames = 0
            for s, (lo, hi) in enumerate(kept):
                if recipe == "loop" and s == 1:
                    # The dusk revisit continues the first pass's walk, in its file.
                    with open(p, "a") as f:
                        for i in range(lo, hi):
                            mapping.setdefault(i, []).append(frames)
                            frames += 1
                            f.write(as_revisit(night_head, night_rows[i], i, 3600.0, db_head))
                    continue
                p = f"{prefix}_db{s}." + ("csv" if gnss else "txt")
                # The "twice" recipe's second segment is the night survey of the same places.
                head, body = (night_head, night_rows) if recipe.startswith("twice") and s == 1 else (
                    (db_head, db_rows) if gnss else (None, None))
                with open(p, "w") as f:
                    if gnss:
                        f.write("".join(head))
                    for i in range(lo, hi):
                        mapping.setdefault(i, []).append(frames)
                        frames += 1
                        f.write(body[i] if gnss else db[i] + "\n")
                trav += ["--traversal", p]
            # The query walk as places of the query list, in walking order.
            order = list(range(len(q)))
            if recipe in ("leave_mid", "stand_off", "alternate", "back"):
                if gnss:
                    print(f"{name:14} {recipe:6} (recipe for datasets without GNSS)")
                    continue
                nq = len(q)
                if recipe == "leave_mid":
                    order = list(range(nq // 4)) + list(range(5 * nq // 8, nq))
                elif recipe == "back":
                    order = list(range(nq - 1, -1, -1))
                elif recipe == "stand_off":
                    stand = 5 * nq // 8
                    order = list(range(stand + 1)) + [stand] * 20 + list(range(stand + 1, nq))
                else:
                    rng = random.Random(20261224)
                    order, on, off, turn = [], 0, nq // 2 + tol + 1, 0
                    while on < nq // 2 and off < nq:
                        k = rng.randint(5, 15)
                        if turn % 2 == 0:
                            order += list(range(on, min(on + k, nq // 2)))
                            on += k
                        else:
                            order += list(range(off, min(off + k, nq)))
                            off += k
                        turn += 1
                # A manifest: a place seen again is a frame of its own (ids are unique).
                query_input = prefix + "_q.csv"
                with open(query_input, "w") as f:
                    f.write("# derived query walk of the " + recipe + " recipe\n"
                            "frame_id,timestamp_s,color\n")
                    for k, i in enumerate(order):
                        f.write(f"q{k:05d}_{i},{k},{q[i]}\n")
            if query_input is None:
                query_input = base_query = prefix + "_q.txt"
                with open(query_input, "w") as f:
                    f.write("".join(x + "\n" for x in q))
            accepted = [sorted(k for j in range(i - tol, i + tol + 1) if j in mapping
                               for k in mapping[j]) for i in order]
            with open(prefix + "_gt.csv", "w") as f:
                f.write("# derived: map of part of the database traversal; empty = not in map\n")
                for i, acc in enumerate(accepted):
                    f.write(f"{i}," + " ".join(map(str, acc)) + "\n")
            mp = prefix + ".h5"
            radius_args = ["--gnss-radius-m", str(gnss[2])] if gnss else []
            if not (a.reuse_maps and os.path.exists(mp)):
                subprocess.run([os.path.join(a.tools, "mapbuild"), *trav, "-o", mp,
                                "--channels", channels, *build_args, *radius_args], check=True,
                               stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            for decision in a.decisions.split(","):
                # The ground truth already widens by the tolerance: evaluate at tolerance 0.
                per_query = f"{prefix}_{decision}.jsonl"
                out = subprocess.run([os.path.join(a.tools, "mapmatch"), "--map", mp, "--query",
                                      query_input, "--ground-truth", prefix + "_gt.csv",
                                      "--tolerance", "0", "--decision", decision, "--json",
                                      "--output", per_query, *a.mapmatch_arg],
                                     check=True, capture_output=True, text=True).stdout
                e = json.loads(out)
                e.update(dataset=name, recipe=recipe, decision=decision)
                # Not-in-map queries by outcome, and how many had a non-empty GNSS gate.
                nim = {i for i, acc in enumerate(accepted) if not acc}
                gate = {"empty_gate": 0, "refused": 0, "reported": 0, "gated_nonempty": 0}
                # The evidence itself (calibrated decision): consensus scores of the ungated
                # off-route queries and of the ungated in-map queries whose cone winner is
                # right, to set beside the null's bar (mapmatch --null-summary; gated queries
                # are ranked against their gate's null instead).
                off_cons, in_cons = [], []
                # Rows are joined to the ground truth by position, as mapmatch does: a row's
                # query_index counts the matcher's successful queries (-1 for an error row).
                with open(per_query) as f:
                    for qi, line in enumerate(f):
                        r = json.loads(line)
                        if r.get("consensus") is not None and not r["gated"]:
                            if qi in nim:
                                off_cons.append(r["consensus"])
                            elif r["window_winner"] in accepted[qi]:  # Consensus is j*'s.
                                in_cons.append(r["consensus"])
                        if qi not in nim:
                            continue
                        key = {"no_candidates": "empty_gate", "matched": "reported"}.get(
                            r["status"], "refused")
                        gate[key] += 1
                        gate["gated_nonempty"] += int(r["gated"] and r["num_candidates"] > 0)
                e["not_in_map_outcomes"] = gate
                if decision == "calibrated":
                    q_at = lambda v, p: sorted(v)[int(p * (len(v) - 1))] if v else None
                    e["consensus"] = {"off_route_max": max(off_cons) if off_cons else None,
                                      "off_route_q90": q_at(off_cons, 0.9),
                                      "inmap_correct_q15": q_at(in_cons, 0.15),
                                      "inmap_correct_median": q_at(in_cons, 0.5)}
                rows.append(e)
                lit = e["literature"]

                def f(v):
                    return "   -  " if v is None else f"{v:6.3f}"
                delays = lambda k: ",".join(str(d["frames"]) + ("+" if d["censored"] else "")
                                            for d in e[k]) or "-"
                print(f"{name:14} {recipe:6} {decision:10} {e['num_not_in_map']:4d} "
                      f"{f(e['false_alarm_rate']):>8} {f(e['inmap_precision'])} "
                      f"{f(e['inmap_recall'])} {f(e['hindsight']['inmap_recall'])} "
                      f"{f(lit['recall_at'].get('1'))} "
                      f"{f(lit['recall_at'].get('5'))} {f(lit['recall_at'].get('10'))} "
                      f"{f(lit['average_precision'])} {f(lit['recall_at_100p'])} "
                      f"{f(e['precision'])} {f(e['recall'])} "
                      f"{'%d/%d/%d (%d)' % (gate['empty_gate'], gate['refused'], gate['reported'], gate['gated_nonempty']) if gnss else '-':17} "
                      f"{delays('frames_to_not_in_map'):11} "
                      f"{delays('frames_to_relocalise')}")
    print("\nconsensus scores of ungated queries, calibrated decision (compare with mapmatch "
          "--map MAP --null-summary):")
    print(f"{'dataset':14} {'recipe':6} {'off max':>8} {'off q90':>8} {'in q15':>8} {'in med':>8}")
    for e in rows:
        if e["decision"] != "calibrated":
            continue
        c = e["consensus"]
        g = lambda k: "       -" if c[k] is None else f"{c[k]:8.3f}"
        print(f"{e['dataset']:14} {e['recipe']:6} {g('off_route_max')} {g('off_route_q90')} "
              f"{g('inmap_correct_q15')} {g('inmap_correct_median')}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
