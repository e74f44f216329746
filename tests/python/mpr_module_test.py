"""Tests of the `mpr` Python module (run by ctest with /usr/bin/python3): reading maps, matching,
threads, and the API contract an app relies on (argument errors, paths, close, interpreter exit).

usage: mpr_module_test.py MAKE_MATCH_TEST_MAP MAKE_TEST_MAP SOURCE_DIR
The maps are made by the C++ test helpers: a real one (examples/nordland summer, real GPS,
GIST + LDB at 64x32) and a synthetic one with a BoW channel (tests/map/reader/make_test_map).
Every array read_map returns is compared with h5py's reading of the same file.
"""
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import unittest

import h5py
import numpy as np

import mpr

MAKE_MATCH_MAP, MAKE_TEST_MAP, SRC = sys.argv[1:4]
EX = os.path.join(SRC, "examples", "nordland")
TMP = tempfile.mkdtemp()
REAL = os.path.join(TMP, "summer.h5")
SYNTH = os.path.join(TMP, "synth.h5")
subprocess.run([MAKE_MATCH_MAP, REAL, os.path.join(EX, "summer.txt"),
                os.path.join(EX, "gps_summer.csv"), "64", "32", "500", "gist/color", "ldb/color"],
               check=True)
subprocess.run([MAKE_TEST_MAP, SYNTH, "--seed", "7", "--segments", "2"], check=True)
WINTER = [os.path.join(EX, line.strip()) for line in open(os.path.join(EX, "winter.txt"))
          if line.strip() and not line.startswith("#")]


def gil_gap_ratios(call, times):
    """Runs call() `times` times while a Python thread records the time of every loop turn.
    With the GIL held through a call's C++ part that thread cannot run meanwhile; released, its
    samples cover the call without a long gap. Returns each call's largest gap / its duration
    (sorted) and the calls' (start, end) times."""
    samples, stop = [], threading.Event()

    def tick():
        while not stop.is_set():
            samples.append(time.perf_counter())

    t = threading.Thread(target=tick)
    t.start()
    spans = []
    for _ in range(times):
        t0 = time.perf_counter()
        call()
        spans.append((t0, time.perf_counter()))
    stop.set()
    t.join()
    ratios = []
    for t0, t1 in spans:
        inside = [t0] + [s for s in samples if t0 < s < t1] + [t1]
        ratios.append(max(b - a for a, b in zip(inside, inside[1:])) / (t1 - t0))
    return sorted(ratios), spans


def h5str(ds):
    return [x.decode() if isinstance(x, bytes) else x for x in ds[()]]


class ReadMapTest(unittest.TestCase):
    def check_against_h5py(self, path):
        m = mpr.read_map(path)
        with h5py.File(path, "r") as f:
            n = int(f["frames"].attrs["count"])
            self.assertEqual(m.num_frames, n)
            self.assertEqual(m.frame_ids, h5str(f["frames/id"]))
            for k in ["lat_deg", "lon_deg", "easting_m", "northing_m", "alt_m", "accuracy_m",
                      "timestamp_s"]:
                a = getattr(m, k)
                self.assertEqual(a.dtype, np.float64, k)
                self.assertEqual(a.shape, (n,), k)
                np.testing.assert_array_equal(a, f["frames/" + k][()], err_msg=k)
            np.testing.assert_array_equal(m.segment, f["frames/segment"][()])
            self.assertEqual([s["name"] for s in m.segments], h5str(f["segments/name"]))
            self.assertEqual([s["frame_count"] for s in m.segments],
                             list(f["segments/frame_count"][()]))
            for name, rows in m.channels.items():
                g = f["channels/" + name]
                info = m.channel_info[name]
                metric = g.attrs["metric"]
                self.assertEqual(info["metric"], metric.decode() if isinstance(metric, bytes) else metric)
                self.assertEqual(info["dimension"], int(g.attrs["dimension"]))
                if info["kind"] == "bow":
                    self.assertEqual(rows["shape"], (n, info["dimension"]))
                    np.testing.assert_array_equal(rows["indptr"], g["indptr"][()])
                    np.testing.assert_array_equal(rows["indices"], g["word"][()])
                    np.testing.assert_array_equal(rows["data"], g["weight"][()])
                    self.assertEqual(rows["indptr"].dtype, np.int64)
                    self.assertEqual(rows["indices"].dtype, np.uint32)
                    self.assertEqual(rows["data"].dtype, np.float32)
                    self.assertEqual(len(rows["indptr"]), n + 1)
                else:
                    self.assertEqual(rows.shape, (n, info["dimension"]))
                    np.testing.assert_array_equal(rows, g["data"][()])
            self.assertEqual(set(m.channels), set(m.channel_info))
            self.assertEqual(m.matcher_params["n_q"], int(f["matcher"].attrs["n_q"]))
        return m

    def test_real_map(self):
        m = self.check_against_h5py(REAL)
        self.assertEqual(m.matcher_params["gnss_radius_m"], 500)
        self.assertEqual(set(m.channels), {"gist/color", "ldb/color"})
        self.assertEqual(m.channels["ldb/color"].dtype, np.uint8)
        self.assertEqual(m.channels["gist/color"].dtype, np.float32)
        self.assertEqual((m.image_width, m.image_height), (64, 32))
        self.assertEqual(m.utm_zone, 33)  # Nordland railway, Norway
        # The real GPS of gps_summer.csv, frame by frame.
        gps = {}
        with open(os.path.join(EX, "gps_summer.csv")) as f:
            gps_lines = f.read().splitlines()[1:]
        for line in gps_lines:
            name, lat, lon = line.split(",")
            gps[os.path.basename(name)] = (float(lat), float(lon))
        checked = 0
        for i, fid in enumerate(m.frame_ids):
            key = os.path.basename(m.color_sources[i])
            if key in gps:
                self.assertAlmostEqual(m.lat_deg[i], gps[key][0], places=9)
                self.assertAlmostEqual(m.lon_deg[i], gps[key][1], places=9)
                checked += 1
        self.assertGreater(checked, 100)

    def test_sparse_bow_map(self):
        m = self.check_against_h5py(SYNTH)
        bow = m.channels["bow/color"]
        indptr, idx, data = bow["indptr"], bow["indices"], bow["data"]
        for r in range(m.num_frames):  # The documented row form: each row L1-normalised.
            row = data[indptr[r]:indptr[r + 1]]
            if len(row):
                self.assertAlmostEqual(float(row.sum()), 1.0, places=4)
                self.assertTrue(np.all(np.diff(idx[indptr[r]:indptr[r + 1]].astype(np.int64)) > 0))
        self.assertEqual(len(m.segments), 2)
        self.assertIsNotNone(m.vocabulary_fingerprint)

    def test_only_some_channels(self):
        m = mpr.read_map(REAL, channels="gist/color")
        self.assertEqual(list(m.channels), ["gist/color"])

    def test_errors_carry_library_message(self):
        with self.assertRaises(mpr.Error) as e:
            mpr.read_map(os.path.join(TMP, "nothere.h5"))
        self.assertIn("nothere.h5: no such file", str(e.exception))
        self.assertEqual(e.exception.code, "not found")
        text = os.path.join(TMP, "text.h5")
        with open(text, "w") as f:
            f.write("not a map\n")
        with self.assertRaisesRegex(mpr.Error, "text.h5: not an HDF5 file"):
            mpr.read_map(text)
        with self.assertRaisesRegex(mpr.Error, "no channel 'gist/depth'"):
            mpr.Matcher(REAL, channels=["gist/depth"])
        with self.assertRaisesRegex(mpr.Error, "v_max"):
            mpr.Matcher(REAL, v_min=1.0, v_max=0.5)
        with self.assertRaisesRegex(TypeError, "unknown option 'bogus'"):
            mpr.Matcher(REAL, bogus=1)


class MatcherTest(unittest.TestCase):
    def test_push_path_and_array_agree(self):
        a = mpr.Matcher(REAL, gnss_gating=False)
        b = mpr.Matcher(REAL, gnss_gating=False)
        for i, path in enumerate(WINTER[:30]):
            ra = a.push(path, id="w%d" % i)
            img = mpr.load_image(path)
            self.assertEqual(img.dtype, np.uint8)
            self.assertEqual(img.shape[2], 3)
            rb = b.push(img, id="w%d" % i)
            for r in (ra, rb):
                for k in ["status", "best_frame", "window_winner", "frame_index", "score",
                          "lat_deg", "query_index", "channels", "top", "gated", "num_candidates"]:
                    self.assertIn(k, r)
                # The place told is the window's winner or the frame before it.
                self.assertIn(r["window_winner"] - r["best_frame"], (0, 1))
            for k in ["status", "best_frame", "window_winner", "frame_index", "score", "top",
                      "query_id"]:
                self.assertEqual(ra[k], rb[k], k)
            self.assertEqual(ra["query_index"], i)
            self.assertFalse(ra["gated"])

    def test_matches_like_mapmatch_json(self):
        # The dict is mapmatch's JSON line: same keys as MatchResultToJson.
        r = mpr.Matcher(REAL).push(WINTER[50])
        self.assertEqual(json.loads(json.dumps(r)), r)
        self.assertIn(r["status"], ("matched", "not_in_map", "no_candidates"))

    def test_fix_gates(self):
        m = mpr.read_map(REAL)
        j = int(np.flatnonzero(np.isfinite(m.lat_deg))[100])
        fix = (float(m.lat_deg[j]), float(m.lon_deg[j]))
        mt = mpr.Matcher(REAL)
        r = mt.push(WINTER[j], fix=fix)
        self.assertTrue(r["gated"] and r["has_fix"])
        self.assertLess(r["num_candidates"], m.num_frames)
        r = mt.push(WINTER[j + 1], fix={"lat_deg": fix[0], "lon_deg": fix[1], "accuracy_m": 5.0})
        self.assertTrue(r["gated"])
        r = mt.push(WINTER[j + 2])
        self.assertFalse(r["gated"] or r["has_fix"])
        with self.assertRaisesRegex(ValueError, "unknown key 'lat'"):
            mt.push(WINTER[j], fix={"lat": 1, "lon_deg": 2})
        # A fix given is a position: NaN or out of range is refused, not matched ungated.
        for bad in [(float("nan"), fix[1]), (fix[0], 200.0), {"lat_deg": None, "lon_deg": 1.0}]:
            with self.assertRaisesRegex(ValueError, "is no position"):
                mt.push(WINTER[j], fix=bad)
        for acc in [-1.0, 0.0, float("inf")]:  # As the CLI: finite and > 0 (None = unknown).
            with self.assertRaisesRegex(ValueError, "accuracy_m .* must be finite and > 0"):
                mt.push(WINTER[j], fix={"lat_deg": fix[0], "lon_deg": fix[1], "accuracy_m": acc})
        self.assertEqual(mt.queries_since_reset, 3)

    def test_push_descriptors_replays_map_rows(self):
        m = mpr.read_map(REAL)
        mt = mpr.Matcher(REAL, gnss_gating=False)
        start = 150
        for j in range(start, start + 15):
            r = mt.push_descriptors({c: m.channels[c][j] for c in mt.channels})
        # After a full window of exact rows, the sequence sits on the last replayed frame.
        self.assertEqual(r["best_frame"], start + 14)
        self.assertEqual(r["status"], "matched")
        self.assertEqual(mt.queries_since_reset, 15)
        mt.reset()
        self.assertEqual(mt.queries_since_reset, 0)
        r = mt.push_descriptors({c: m.channels[c][7] for c in mt.channels})
        self.assertEqual(r["query_index"], 0)
        with self.assertRaisesRegex(mpr.Error, "gist/color"):
            mt.push_descriptors({"gist/color": np.zeros(3, np.float32),
                                 "ldb/color": m.channels["ldb/color"][0]})
        self.assertEqual(mt.queries_since_reset, 1)  # An error leaves the walk unchanged.
        good = {c: m.channels[c][7] for c in mt.channels}
        # A misspelt channel, the wrong element type, a NaN element: refused, naming the cause.
        with self.assertRaisesRegex(mpr.Error, "'gist/colour' is not a channel name"):
            mt.push_descriptors(dict(good, **{"gist/colour": m.channels["gist/color"][7]}))
        with self.assertRaisesRegex(TypeError, r"ldb/color.*uint8 array \(\d+ bytes\), got "
                                               "dtype float32"):
            mt.push_descriptors(dict(good, **{"ldb/color": good["ldb/color"].astype(np.float32)}))
        with self.assertRaisesRegex(TypeError, r"gist/color.*float32 array"):
            mt.push_descriptors(dict(good, **{"gist/color": np.zeros(1152, np.uint8)}))
        # A channel the matcher does not enable is ignored, as documented.
        only_gist = mpr.Matcher(REAL, gnss_gating=False, channels=["gist/color"])
        r = only_gist.push_descriptors(good)
        self.assertEqual([c["channel"] for c in r["channels"]], ["gist/color"])
        nan = good["gist/color"].copy()
        nan[3] = np.nan
        with self.assertRaisesRegex(mpr.Error, "element 3 is NaN"):
            mt.push_descriptors(dict(good, **{"gist/color": nan}))
        self.assertEqual(mt.queries_since_reset, 1)

    def test_bad_images(self):
        mt = mpr.Matcher(REAL)
        with self.assertRaisesRegex(mpr.Error, "nope.png"):
            mt.push(os.path.join(TMP, "nope.png"))
        with self.assertRaisesRegex(TypeError, "uint8"):
            mt.push(np.zeros((32, 64, 3), np.float32))
        with self.assertRaisesRegex(mpr.Error, "smaller than the 8x8"):
            mt.push(np.zeros((2, 2, 3), np.uint8))
        with self.assertRaisesRegex(ValueError, "C-contiguous"):
            mt.push(np.zeros((32, 64, 3), np.uint8)[:, ::2])
        self.assertEqual(mt.queries_since_reset, 0)

    def test_gil_released_while_matching(self):
        # Large frames (gil_gap_ratios: another thread's samples cover a released push).
        mt = mpr.Matcher(REAL, gnss_gating=False)
        rng = np.random.default_rng(3)  # seeded noise frame (derived data, not a camera image)
        big = rng.integers(0, 256, size=(1800, 2400, 3), dtype=np.uint8)
        ratios, spans = gil_gap_ratios(lambda: mt.push(big), 8)
        # Measured on the 2-core machine: median 0.2 released, 0.6 with the GIL held.
        self.assertLess(ratios[len(ratios) // 2], 0.4, (ratios, spans))

    def test_threads_with_own_matchers_agree(self):
        ref = mpr.Matcher(REAL, gnss_gating=False)
        want = [ref.push(p)["best_frame"] for p in WINTER[:40]]
        out = {}

        def run(k):
            mt = mpr.Matcher(REAL, gnss_gating=False)
            out[k] = [mt.push(p)["best_frame"] for p in WINTER[:40]]

        ts = [threading.Thread(target=run, args=(k,)) for k in range(2)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        self.assertEqual(out[0], want)
        self.assertEqual(out[1], want)

    def test_options(self):
        mt = mpr.Matcher(REAL, n_q=5, threshold=0.2, weights={"gist/color": 2.0})
        o = mt.options
        self.assertEqual(o["n_q"], 5)
        self.assertEqual(o["threshold"], 0.2)
        self.assertEqual(o["weights"]["gist/color"], 2.0)
        self.assertEqual(o["gnss_radius_m"], 500)
        self.assertEqual(mt.num_frames, mpr.read_map(REAL).num_frames)
        # The calibrated decision is the default; the paper's stays selectable.
        self.assertEqual(o["decision"], "calibrated")
        self.assertEqual(o["confidence_threshold"], 0.97)
        top = mt.max_full_window_confidence
        self.assertTrue(0.0 < top < 1.0)
        # No ungated full-window query gets more than the map's null allows.
        ungated = mpr.Matcher(REAL, gnss_gating=False)
        top10 = ungated.max_full_window_confidence
        self.assertNotEqual(top10, top)  # n_q 10 against n_q 5: other null windows.
        n_q = ungated.options["n_q"]
        for k in range(n_q + 5):
            r = ungated.push(WINTER[k])
            if k >= n_q - 1:  # Full windows.
                self.assertLessEqual(r["confidence"], top10)
        paper = mpr.Matcher(REAL, decision="paper", confidence_threshold=0.9)
        self.assertEqual(paper.options["decision"], "paper")
        self.assertEqual(paper.options["confidence_threshold"], 0.9)
        self.assertTrue(np.isnan(paper.max_full_window_confidence))
        r = paper.push(WINTER[50])
        self.assertEqual(r["decision"], "paper")
        with self.assertRaisesRegex(mpr.Error, "calibrated"):
            mpr.Matcher(REAL, decision="sometimes")

    def test_stationary_fraction(self):
        # The same picture twice: the second is stationary (not entered, not reported) by
        # default, and an ordinary query with the test off.
        m = mpr.read_map(REAL)
        for fraction, stationary in ((None, True), (0.0, False)):
            kw = {} if fraction is None else {"stationary_fraction": fraction}
            mt = mpr.Matcher(REAL, gnss_gating=False, **kw)
            self.assertEqual(mt.options["stationary_fraction"],
                             0.25 if fraction is None else fraction)
            row = {c: m.channels[c][40] for c in mt.channels}
            self.assertFalse(mt.push_descriptors(row)["stationary"])
            r = mt.push_descriptors(row)
            self.assertEqual(r["stationary"], stationary)
            if stationary:
                self.assertEqual(r["confidence"], 0.0)
                self.assertNotEqual(r["status"], "matched")
            self.assertEqual(mt.queries_since_reset, 2)
        with self.assertRaisesRegex(mpr.Error, "stationary_fraction"):
            mpr.Matcher(REAL, stationary_fraction=1.0)
        with self.assertRaisesRegex(TypeError, "stationary_fraction"):
            mpr.Matcher(REAL, stationary_fraction="a quarter")


class ApiContractTest(unittest.TestCase):
    """The contract an app relies on: wrong Python types are TypeError naming the argument,
    bad values ValueError, never a bare RuntimeError; paths of every kind; an explicit close."""

    def test_empty_trusted_keys_refused(self):
        # An empty key set would open unsigned and tampered maps: refused, not "no check".
        for keys in ([], "", " , "):
            with self.assertRaisesRegex(ValueError, "trusted_keys: no key file given"):
                mpr.read_map(REAL, trusted_keys=keys)
            with self.assertRaisesRegex(ValueError, "trusted_keys: no key file given"):
                mpr.Matcher(REAL, trusted_keys=keys)
        # Spaces inside a key's path are kept (only those around each item are dropped).
        with self.assertRaisesRegex(mpr.Error, "/no such/my keys/k.pub"):
            mpr.read_map(REAL, trusted_keys=" /no such/my keys/k.pub , ")
        with self.assertRaisesRegex(mpr.Error, "/no such/k.pub"):
            mpr.Matcher(REAL, trusted_keys=[__import__("pathlib").Path("/no such/k.pub")])
        with self.assertRaisesRegex(ValueError, "channels: empty"):
            mpr.Matcher(REAL, channels=[])

    def test_wrong_types_name_the_argument(self):
        mt = mpr.Matcher(REAL)
        img = mpr.load_image(WINTER[0])
        for fix, pattern in [("64.9,13", "fix: expected None"), (5, "fix: expected None"),
                             (["64.9", "13"], r"fix\[0\]: expected a number or None, got str"),
                             ({"lat_deg": "64.9", "lon_deg": 13},
                              r"fix\['lat_deg'\]: expected a number or None, got str")]:
            with self.assertRaisesRegex(TypeError, pattern):
                mt.push(img, fix=fix)
        self.assertEqual(mt.queries_since_reset, 0)
        m = mpr.read_map(REAL)
        j = int(np.flatnonzero(np.isfinite(m.lat_deg))[10])
        # None for an unknown altitude in the tuple form, as in the dict form.
        r = mt.push(img, fix=(m.lat_deg[j], m.lon_deg[j], None, 5.0))
        self.assertTrue(r["gated"])
        for kw, pattern in [({"n_q": "10"}, "n_q: expected an int, got str"),
                            ({"n_q": 10.5}, "n_q: expected an int, got float"),
                            ({"n_q": None}, "n_q: expected an int, got NoneType"),
                            ({"weights": [1, 2]}, "weights: expected a dict"),
                            ({"gnss_gating": "no"}, "gnss_gating: expected True or False"),
                            ({"decision": None}, "decision: expected a str"),
                            ({"threshold": "high"}, "threshold: expected a number")]:
            with self.assertRaisesRegex(TypeError, pattern):
                mpr.Matcher(REAL, **kw)
        with self.assertRaisesRegex(ValueError, "n_q: 1099511627776 is out of range"):
            mpr.Matcher(REAL, n_q=2 ** 40)
        with self.assertRaisesRegex(ValueError, r"shape \(H, W\) or \(H, W, C\) with C = 1, 3 "
                                                r"or 4, got \(32, 64, 2\)"):
            mt.push(np.zeros((32, 64, 2), np.uint8))
        with self.assertRaisesRegex(ValueError, r"an empty image, shape \(0, 64, 3\)"):
            mt.push(np.zeros((0, 64, 3), np.uint8))
        with self.assertRaisesRegex(ValueError, r"an empty image, shape \(0, 64\)"):
            mt.push(np.zeros((0, 64), np.uint8))

    def test_paths(self):
        import pathlib
        m = mpr.read_map(pathlib.Path(REAL))
        self.assertEqual(m.num_frames, mpr.read_map(REAL.encode()).num_frames)
        # The file's own schema version.
        with h5py.File(REAL, "r") as f:
            want = (int(f.attrs["schema_version_major"]), int(f.attrs["schema_version_minor"]))
        self.assertEqual(m.schema_version, want)
        mt = mpr.Matcher(pathlib.Path(REAL), gnss_gating=False)
        with self.assertRaisesRegex(ValueError, "path: the path holds a NUL byte"):
            mpr.Matcher(REAL + "\x00junk")
        with self.assertRaisesRegex(ValueError, "path: the path holds a NUL byte"):
            mpr.read_map(REAL + "\x00junk")
        with self.assertRaisesRegex(TypeError, "path: expected a path"):
            mpr.read_map(5)
        # An image whose name is not UTF-8 (os.fsencode's surrogate escapes) and a bytes path.
        odd = os.path.join(TMP.encode(), b"caf\xe9.png")
        with open(WINTER[3], "rb") as src, open(odd, "wb") as dst:
            dst.write(src.read())
        r_odd = mt.push(os.fsdecode(odd))
        mt.reset()
        r_bytes = mt.push(odd)
        mt.reset()
        r_ref = mt.push(WINTER[3])
        self.assertEqual(r_odd["best_frame"], r_ref["best_frame"])
        self.assertEqual(r_bytes["best_frame"], r_ref["best_frame"])
        self.assertEqual(mpr.load_image(odd).shape, mpr.load_image(WINTER[3]).shape)

    def test_pickled_arrays_and_aliases(self):
        # Arrays that came through pickle (a frame from a multiprocessing.Queue) carry an equal
        # but separate dtype object: taken like any other (they were refused as "uint8").
        import pickle
        m = mpr.read_map(REAL)
        mt = mpr.Matcher(REAL, gnss_gating=False)
        frame = pickle.loads(pickle.dumps(mpr.load_image(WINTER[3])))
        r_pickled = mt.push(frame)
        mt.reset()
        self.assertEqual(r_pickled["best_frame"], mt.push(WINTER[3])["best_frame"])
        mt.reset()
        rows = {c: pickle.loads(pickle.dumps(m.channels[c][7])) for c in mt.channels}
        self.assertEqual(mt.push_descriptors(rows)["channels"][1]["frame"], 7)
        # A big-endian uint16 is not the native one the depth image needs.
        with self.assertRaisesRegex(TypeError, "uint8 or uint16"):
            mt.push(frame, depth=np.zeros((32, 64), ">u2"))
        # A channel under its alias ("ldb/ir") is that channel: its row was replaced by an
        # empty one before.
        ir = os.path.join(TMP, "ir.h5")
        subprocess.run([MAKE_MATCH_MAP, ir, os.path.join(EX, "summer.txt"), "-", "64", "32",
                        "500", "gist/color", "ldb/infrared"], check=True)
        mi = mpr.read_map(ir)
        mt = mpr.Matcher(ir)
        row = {"gist/color": mi.channels["gist/color"][7],
               "ldb/ir": mi.channels["ldb/infrared"][7]}
        r = mt.push_descriptors(row)
        self.assertEqual({c["channel"]: c["frame"] for c in r["channels"]},
                         {"gist/color": 7, "ldb/infrared": 7})
        with self.assertRaisesRegex(ValueError, "given twice"):
            mt.push_descriptors(dict(row, **{"ldb/infrared": mi.channels["ldb/infrared"][7]}))

    def test_names_that_are_not_utf8(self):
        # Library messages and map fields holding bytes that are not UTF-8 (a Latin-1 path) are
        # str with surrogate escapes (os.fsdecode's), never a UnicodeDecodeError.
        missing = os.path.join(TMP.encode(), b"\xffmissing.h5")
        with self.assertRaises(mpr.Error) as e:
            mpr.read_map(missing)
        self.assertEqual(os.fsencode(str(e.exception)).count(b"\xffmissing.h5"), 1)
        with self.assertRaises(mpr.Error):
            mpr.Matcher(missing)
        latin = os.path.join(TMP.encode(), b"\xffmap.h5")
        with open(REAL, "rb") as src, open(latin, "wb") as dst:
            dst.write(src.read())
        m = mpr.read_map(latin)
        self.assertEqual(os.fsencode(m.path), latin)
        self.assertIn("frames", repr(m))
        odd = os.path.join(TMP, "odd.h5")
        with open(REAL, "rb") as src, open(odd, "wb") as dst:
            dst.write(src.read())
        with h5py.File(odd, "r+") as f:
            ids = f["frames/id"]
            ids[0] = b"/data/\xffimg.jpg"
        self.assertEqual(os.fsencode(mpr.read_map(odd).frame_ids[0]), b"/data/\xffimg.jpg")

    def test_verify_checksums_takes_a_bool_only(self):
        with self.assertRaises(TypeError):
            mpr.read_map(REAL, verify_checksums=None)
        with self.assertRaises(TypeError):
            mpr.read_map(REAL, verify_checksums=0)
        self.assertEqual(mpr.read_map(REAL, verify_checksums=False).num_frames,
                         mpr.read_map(REAL).num_frames)
        # channels=None means every channel, for the Matcher as for read_map.
        self.assertEqual(mpr.Matcher(REAL, channels=None).channels, mpr.Matcher(REAL).channels)

    def test_push_descriptors_checks_and_id(self):
        m = mpr.read_map(REAL)
        mt = mpr.Matcher(REAL, gnss_gating=False)
        good = {c: m.channels[c][7] for c in mt.channels}
        r = mt.push_descriptors(good, id="row7")
        self.assertEqual(r["query_id"], "row7")
        with self.assertRaisesRegex(TypeError, r"gist/color.*float32 array.*got dtype int32"):
            mt.push_descriptors(dict(good, **{"gist/color": good["gist/color"].astype(np.int32)}))
        with self.assertRaisesRegex(ValueError, "gist/color.*expected a 1-D row"):
            mt.push_descriptors(dict(good, **{"gist/color": good["gist/color"].reshape(-1, 2)}))
        with self.assertRaisesRegex(TypeError, "gist/color.*takes a 1-D float32 array, got dict"):
            mt.push_descriptors(dict(good, **{"gist/color": {"indices": [1], "data": [1.0]}}))
        # A row of a channel that is not enabled is ignored, whatever it holds.
        only_gist = mpr.Matcher(REAL, gnss_gating=False, channels=["gist/color"])
        only_gist.push_descriptors(dict(good, **{"ldb/color": "not a row"}))
        self.assertEqual(mt.queries_since_reset, 1)

    def test_map_locked_by_a_writer_is_not_corrupt(self):
        # Another process holds the file open for writing (HDF5 locks it): an I/O error saying
        # so, not "corrupt" (an app could delete a good map for that).
        import shutil
        locked = os.path.join(TMP, "locked.h5")
        shutil.copy(REAL, locked)
        holder = subprocess.Popen(
            [sys.executable, "-c", "import h5py, sys\n"
             f"f = h5py.File({locked!r}, 'r+')\nprint('open', flush=True)\nsys.stdin.read()"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            self.assertEqual(holder.stdout.readline().strip(), "open")
            with self.assertRaisesRegex(mpr.Error, "locked.h5: the file is locked by another "
                                                   "process") as e:
                mpr.read_map(locked)
            self.assertEqual(e.exception.code, "I/O error")
        finally:
            holder.communicate("", timeout=60)
        self.assertEqual(mpr.read_map(locked).num_frames, mpr.read_map(REAL).num_frames)

    def test_close(self):
        mt = mpr.Matcher(REAL, gnss_gating=False)
        mt.push(WINTER[0])
        mt.close()
        mt.close()  # idempotent
        for call in (lambda: mt.push(WINTER[1]), lambda: mt.channels, lambda: mt.reset(),
                     lambda: mt.queries_since_reset, lambda: mt.options):
            with self.assertRaisesRegex(mpr.Error, "the matcher is closed"):
                call()
        # Python code run during a call (a row's __array__) closes the matcher: the call ends
        # with mpr.Error, the process does not crash (it did: the matcher was freed under it).
        m = mpr.read_map(REAL)
        victim = mpr.Matcher(REAL, gnss_gating=False)
        row = m.channels["gist/color"][3]

        class Closing:
            def __array__(self, dtype=None):
                victim.close()
                return row

        with self.assertRaisesRegex(mpr.Error, "the matcher is closed"):
            victim.push_descriptors({"gist/color": Closing(),
                                     "ldb/color": m.channels["ldb/color"][3]})
        with mpr.Matcher(REAL, gnss_gating=False) as w:
            self.assertEqual(w.push(WINTER[0])["query_index"], 0)
        with self.assertRaisesRegex(mpr.Error, "the matcher is closed"):
            w.push(WINTER[0])

    def test_objects_made_by_new_alone_raise(self):
        # cls.__new__(cls) without __init__ (as copy and pickle machinery call it) gives an
        # object whose C++ part was never made: every attribute and method raises TypeError
        # (pybind11 2.10 handed them raw storage: RouteMap.__new__(RouteMap).accuracy_m crashed
        # the interpreter). Run in a child process so that a crash is a failure, not the end.
        script = textwrap.dedent("""
            import copy, sys
            import numpy as np
            import mpr
            calls = 0
            for cls in (mpr.RouteMap, mpr.Matcher):
                obj = cls.__new__(cls)
                for name in dir(cls):
                    # The module's own attributes (an inherited __repr__ reads no C++ part).
                    if name not in vars(cls) or (name.startswith("_") and
                                                 name not in ("__repr__", "__enter__",
                                                              "__exit__")):
                        continue
                    attr = getattr(cls, name)
                    if isinstance(attr, property):
                        call = lambda: getattr(obj, name)
                    elif name == "__exit__":
                        call = lambda: obj.__exit__(None, None, None)
                    elif name == "push":
                        call = lambda: obj.push(np.zeros((8, 8, 3), np.uint8))
                    elif name == "push_descriptors":
                        call = lambda: obj.push_descriptors({})
                    else:
                        call = lambda: getattr(obj, name)()
                    try:
                        call()
                    except TypeError as e:
                        assert "was made by calling mpr." + cls.__name__ + ".__new__" in str(e), e
                        calls += 1
                    else:
                        sys.exit(f"{cls.__name__}.{name} did not raise")
            # A copy of a real map object goes through __new__ too: refused, not crashed.
            try:
                copy.copy(mpr.read_map(sys.argv[1])).num_frames
            except TypeError:
                calls += 1
            print(calls)
        """)
        env = dict(os.environ, PYTHONPATH=os.path.dirname(mpr.__file__))
        out = subprocess.run([sys.executable, "-c", script, REAL], capture_output=True, text=True,
                             env=env, timeout=120)
        self.assertEqual(out.returncode, 0, out.stderr + out.stdout)
        self.assertGreaterEqual(int(out.stdout.split()[-1]), 30)
        # Still made the normal way.
        self.assertGreater(mpr.read_map(REAL).num_frames, 0)

    def test_daemon_threads_at_exit(self):
        # Daemon threads still matching when the interpreter exits: Python ends them when they
        # ask for the GIL back; that must not abort the process (it did, rc 134, in 3 of 5).
        script = (
            "import threading, time, numpy as np, mpr\n"
            f"m = mpr.Matcher({REAL!r}, gnss_gating=False)\n"
            "big = np.random.default_rng(1).integers(0, 256, (1200, 1600, 3), dtype=np.uint8)\n"
            "def run():\n"
            "    while True: m.push(big)\n"
            "for _ in range(2): threading.Thread(target=run, daemon=True).start()\n"
            "time.sleep(0.3)\n")
        env = dict(os.environ, PYTHONPATH=os.path.dirname(mpr.__file__))
        for _ in range(5):
            p = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                               text=True, timeout=120)
            self.assertEqual(p.returncode, 0, p.stderr)

    def test_gil_released_while_decoding_a_file(self):
        # As test_gil_released_while_matching, for a path: the file is decoded without the GIL.
        from PIL import Image
        rng = np.random.default_rng(4)  # seeded noise image (derived data, not a camera image)
        big = os.path.join(TMP, "big.jpg")
        Image.fromarray(rng.integers(0, 256, (3000, 4000, 3), dtype=np.uint8)).save(big, quality=90)
        ratios, spans = gil_gap_ratios(lambda: mpr.load_image(big), 5)
        # With the GIL held through the decode the largest gap is the whole call (ratio ~1).
        self.assertLess(ratios[len(ratios) // 2], 0.6, (ratios, spans))


if __name__ == "__main__":
    unittest.main(argv=[sys.argv[0]], verbosity=2)
