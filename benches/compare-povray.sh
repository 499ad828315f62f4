#!/usr/bin/env bash
# POV-Ray 3.7 beside feny on the twin gallery scenes (same planes, spheres, boxes, four lights,
# shadows, mirrors, depth 5; 1920x1080, one sample per pixel), same thread count, whole
# process, alternating, median of ROUNDS paired runs. Prints the side-by-side table of the
# README ("Rendering cost"): wall, CPU (user + system) and peak RSS from /usr/bin/time -v.
#
#   benches/compare-povray.sh [THREADS]          (default 2; ROUNDS=5; GALLERY=folder;
#                                                 FENY=binary to skip the cargo build)
#
# Needs POV-Ray (Debian: apt-get install -y povray) and GNU time (/usr/bin/time); GALLERY is
# the folder holding gallery.pov and gallery.ron (default: the project guide's POV-Ray anchor).
set -euo pipefail
cd "$(dirname "$0")/.."
threads=${1:-2}
rounds=${ROUNDS:-5}
gallery=${GALLERY:-../shared/anchors/povray}
if ! command -v povray >/dev/null; then
  echo "skipped: povray is not installed (Debian: apt-get install -y povray)"
  exit 0
fi
if [ ! -f "$gallery/gallery.pov" ] || [ ! -f "$gallery/gallery.ron" ]; then
  echo "skipped: no gallery.pov and gallery.ron in $gallery (set GALLERY=folder)"
  exit 0
fi
if [ ! -x /usr/bin/time ]; then
  echo "skipped: GNU time (/usr/bin/time) is missing (Debian: apt-get install -y time)"
  exit 0
fi
if [ -n "${FENY:-}" ]; then
  feny=$(realpath "$FENY")
else
  cargo build --release --quiet
  feny=$PWD/target/release/feny
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$gallery/gallery.pov" "$gallery/gallery.ron" "$work/"
cd "$work"
# One timed run: `name round command...`; GNU time's report goes to name.round.time.
run() {
  local name=$1 round=$2
  shift 2
  /usr/bin/time -v -o "$name.$round.time" "$@" >/dev/null 2>&1
}
for round in $(seq "$rounds"); do
  run povray "$round" povray +Igallery.pov +Ogallery-povray.png +W1920 +H1080 -A +WT"$threads" -D +FN -GA
  run feny "$round" "$feny" render gallery.ron -o gallery-feny.png --threads "$threads" -q
  run feny-cast "$round" "$feny" render gallery.ron -o gallery-cast.png --threads "$threads" -q --mode cast
done
# Rays per second per thread from one --stats run of each mode (tracing and shading time only).
"$feny" render gallery.ron -o stats.png --threads "$threads" -q --stats > trace.stats
"$feny" render gallery.ron -o stats.png --threads "$threads" -q --stats --mode cast > cast.stats
python3 - "$rounds" "$threads" "$(povray --version 2>&1 | grep -m1 POV-Ray || true)" <<'PY'
import re, statistics, sys
rounds, threads, pov_version = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
def parse(path):
    text = open(path).read()
    def field(label):
        return re.search(re.escape(label) + r": (.*)", text).group(1).strip()
    wall = field("Elapsed (wall clock) time (h:mm:ss or m:ss)").split(":")
    seconds = sum(float(p) * 60 ** i for i, p in enumerate(reversed(wall)))
    cpu = float(field("User time (seconds)")) + float(field("System time (seconds)"))
    return seconds, cpu, int(field("Maximum resident set size (kbytes)")) / 1024, int(field("Minor (reclaiming a frame) page faults"))
def median(name):
    runs = [parse(f"{name}.{r}.time") for r in range(1, rounds + 1)]
    return [statistics.median(r[i] for r in runs) for i in range(4)]
pov, feny, cast = median("povray"), median("feny"), median("feny-cast")
print(f"gallery 1920x1080, 1 spp, {threads} threads, whole process, median of {rounds} alternating runs")
print(f"POV-Ray: {pov_version}")
print()
print("| | POV-Ray 3.7 | feny (trace) | feny / POV-Ray | feny (cast) |")
print("|---|---:|---:|---:|---:|")
print(f"| wall time | {pov[0]:.2f} s | {feny[0]:.2f} s | {feny[0] / pov[0]:.2f}× | {cast[0]:.2f} s |")
print(f"| CPU time | {pov[1]:.2f} s | {feny[1]:.2f} s | {feny[1] / pov[1]:.2f}× | {cast[1]:.2f} s |")
print(f"| peak RSS | {pov[2]:.1f} MiB | {feny[2]:.1f} MiB | {feny[2] / pov[2]:.2f}× | {cast[2]:.1f} MiB |")
print(f"| minor page faults | {pov[3]:.0f} | {feny[3]:.0f} | | {cast[3]:.0f} |")
print()
for mode in ("trace", "cast"):
    stats = dict(kv.split("=", 1) for line in open(f"{mode}.stats") for kv in line.split()[1:] if "=" in kv)
    rays = sum(int(stats[k]) for k in ("primary_rays", "shadow_rays", "secondary_rays"))
    seconds = float(stats["render_ms"]) / 1e3
    cpu = (feny if mode == "trace" else cast)[1]
    print(f"{mode}: {rays} rays in {seconds:.3f} s = {rays / seconds / threads / 1e6:.2f} Mrays/s per thread "
          f"(wall; {rays / cpu / 1e6:.2f} M per CPU-second of the whole process; primary "
          f"{stats['primary_rays']}, shadow {stats['shadow_rays']}, secondary {stats['secondary_rays']})")
PY
