#!/usr/bin/env bash
# `feny bench` beside the Embree reference harness of ../shared/anchors/embree, on the real
# meshes of ../shared/meshes, same rays (1920x1080, one per pixel centre), same cameras, same
# thread count, alternating, one mesh at a time. Prints the side-by-side table of the README.
#
#   benches/compare-embree.sh [THREADS]        (default 2)
#
# Needs (once): apt-get install -y libembree-dev && cp -r ../shared/anchors /tmp/anchors &&
# /tmp/anchors/embree/build.sh   (shared/ is read-only, so the harness is built in a copy).
set -euo pipefail
cd "$(dirname "$0")/.."
threads=${1:-2}
meshes=${MESHES:-../shared/meshes}
embree=${EMBREE:-/tmp/anchors/embree/embree_bench}
[ -x "$embree" ] || { echo "no Embree harness at $embree (see the header of $0)" >&2; exit 1; }
cargo build --release --quiet
feny=target/release/feny
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
gunzip -c "$meshes/dragon.obj.gz" > "$work/dragon.obj"
cams=(
  "bunny|$meshes/bunny.obj|-0.017,0.135,0.36|-0.017,0.105,0|30"
  "dragon|$work/dragon.obj|-0.006,0.16,0.40|-0.006,0.125,0|30"
  "sponza|$meshes/crytek-sponza/sponza.obj|-1250,200,40|1000,420,40|60"
  "teapot|$meshes/teapot.obj|3.3,3.9,7.2|0.2,1.35,0|40"
)
rounds=${ROUNDS:-3}
for round in $(seq "$rounds"); do
  for entry in "${cams[@]}"; do
    IFS='|' read -r name mesh eye target vfov <<< "$entry"
    cam=(--width 1920 --height 1080 --eye "$eye" --target "$target" --up 0,1,0 --vfov "$vfov" --threads "$threads" --repeat 5 --build-repeat 3)
    "$feny" bench "$mesh" "${cam[@]}" > "$work/$name.feny.$round"
    "$embree" "$mesh" "${cam[@]}" --quality medium --modes single,packet8,occluded1,occluded8 > "$work/$name.embree.$round" 2>/dev/null
  done
done
# Each tracer's best figure over the rounds (fastest build, highest throughput).
python3 - "$work" "$rounds" "$threads" <<'PY'
import re, sys, pathlib, platform
work, rounds, threads = pathlib.Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
def lines(path):
    out = {}
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        kv = dict(p.split("=", 1) for p in parts[1:] if "=" in p)
        key = parts[0]
        if key == "build" and kv.get("quality", "medium") != "medium":
            continue
        out.setdefault(key, kv)
    return out
print("| mesh | triangles | build ms (feny / Embree) | bytes/tri | single | packet8 | occluded1 | occluded8 | hits | tsum rel. diff |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for name in ["bunny", "dragon", "sponza", "teapot"]:
    runs = {t: [lines(work / f"{name}.{t}.{r}") for r in range(1, rounds + 1)] for t in ("feny", "embree")}
    best = lambda t, key, field, pick: pick(float(r[key][field]) for r in runs[t])
    f, e = runs["feny"][0], runs["embree"][0]
    row = [name, f["mesh"]["triangles"],
           f'{best("feny", "build", "ms", min):.1f} / {best("embree", "build", "ms", min):.1f}',
           f'{float(f["build"]["bytes/tri"]):.1f} / {float(e["build"]["bytes/tri"]):.1f}']
    for mode in ["single", "packet8", "occluded1", "occluded8"]:
        row.append(f'{best("feny", mode, "Mrays/s", max):.1f} / {best("embree", mode, "Mrays/s", max):.1f}')
    tf, te = float(f["single"]["tsum"]), float(e["single"]["tsum"])
    row += [f'{f["single"]["hits"]} / {e["single"]["hits"]}', f"{abs(tf - te) / te:.1e}"]
    print("| " + " | ".join(row) + " |")
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
print(f"\nfeny / Embree 3.13.5 (MEDIUM, coherent); Mrays/s at 1920x1080, best pass of 5 after a warm-up;")
print(f"build: fastest of 3; best of {rounds} alternating rounds; {threads} threads on {cpu}.")
PY
