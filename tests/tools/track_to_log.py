#!/usr/bin/env python3
"""Writes a window of a real GNSS track (datasets/gnss_tracks/*/track.csv:
utc_unix_s,lat,lon,alt_m,speed_mps) as a GPX 1.1 track and as NMEA 0183 (GGA + RMC with
checksums, as a receiver writes them), for the video-import tests. The positions and times are
the track's own (real); only the choice of window is ours.

  track_to_log.py TRACK.csv START_S DURATION_S OUT.gpx OUT.nmea
  (START_S = seconds after the track's first sample)
"""
import csv
import datetime
import sys


def nmea(body):
    s = 0
    for c in body:
        s ^= ord(c)
    return "$%s*%02X" % (body, s)


def ddmm(v, lat):
    hemi = ("N" if v >= 0 else "S") if lat else ("E" if v >= 0 else "W")
    v = abs(v)
    d = int(v)
    m = (v - d) * 60
    return ("%02d%09.6f" if lat else "%03d%09.6f") % (d, m), hemi


def main():
    track, start, duration, gpx_path, nmea_path = sys.argv[1:6]
    rows = list(csv.DictReader(open(track)))
    t0 = float(rows[0]["utc_unix_s"]) + float(start)
    t1 = t0 + float(duration)
    pts = [r for r in rows if t0 <= float(r["utc_unix_s"]) <= t1]
    if len(pts) < 2:
        sys.exit("window has fewer than 2 samples")
    with open(gpx_path, "w") as g:
        g.write('<?xml version="1.0" encoding="UTF-8"?>\n'
                '<gpx version="1.1" creator="track_to_log.py" '
                'xmlns="http://www.topografix.com/GPX/1/1"><trk><name>window</name><trkseg>\n')
        for r in pts:
            t = datetime.datetime.fromtimestamp(float(r["utc_unix_s"]), datetime.timezone.utc)
            g.write('<trkpt lat="%s" lon="%s">' % (r["lat"], r["lon"]))
            if r["alt_m"]:
                g.write("<ele>%s</ele>" % r["alt_m"])
            g.write("<time>%s</time></trkpt>\n" % t.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z")
        g.write("</trkseg></trk></gpx>\n")
    with open(nmea_path, "w", newline="\r\n") as n:
        for r in pts:
            t = datetime.datetime.fromtimestamp(float(r["utc_unix_s"]), datetime.timezone.utc)
            hms = t.strftime("%H%M%S.") + "%02d" % (t.microsecond // 10000)
            la, ns = ddmm(float(r["lat"]), True)
            lo, ew = ddmm(float(r["lon"]), False)
            alt = r["alt_m"] or "0"
            n.write(nmea("GPRMC,%s,A,%s,%s,%s,%s,0.0,0.0,%s,,,A" %
                         (hms, la, ns, lo, ew, t.strftime("%d%m%y"))) + "\n")
            n.write(nmea("GNGGA,%s,%s,%s,%s,%s,1,08,1.0,%s,M,0.0,M,," %
                         (hms, la, ns, lo, ew, alt)) + "\n")
    print("%d samples, %s .. %s" % (len(pts), pts[0]["utc_unix_s"], pts[-1]["utc_unix_s"]))


if __name__ == "__main__":
    main()
