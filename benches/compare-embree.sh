#!/usr/bin/env bash
# `feny bench` beside the Embree reference harness of ../shared/anchors/embree, on the real
# meshes of ../shared/meshes and on the generated meshes of benches/gen_meshes.py, same rays
# (1920x1080, one per pixel centre), same cameras, same thread count, alternating, one mesh at
# a time. Prints the side-by-side table of the README.
#
#   benches/compare-embree.sh [THREADS]        (default 2)
#   ONLY=sponza,soup ROUNDS=3 benches/compare-embree.sh 2     (a subset of the meshes)
#   CHRT="chrt -f 10" benches/compare-embree.sh 2     (both tracers at real-time priority, as root:
#                                    on a shared or small guest, other tasks then cannot take a core
#                                    mid-run; the same prefix runs both tracers)
#   ISA=avx2 benches/compare-embree.sh 2     (both tracers held to one instruction set, sse2 or
#                                    avx2: feny's --kernel and Embree's isa= device setting; by
#                                    default each picks the widest this CPU runs)
#
# Needs (once): apt-get install -y libembree-dev && cp -r ../shared/anchors /tmp/anchors &&
# /tmp/anchors/embree/build.sh   (shared/ is read-only, so the harness is built in a copy).
set -euo pipefail
cd "$(dirname "$0")/.."
threads=${1:-2}
meshes=${MESHES:-../shared/meshes}
embree=${EMBREE:-/tmp/anchors/embree/embree_bench}
[ -x "$embree" ] || { echo "no Embree harness at $embree (see the header of $0)" >&2; exit 1; }
# FENY=path/to/feny measures another build of feny (e.g. a copy, while this tree is rebuilt)
if [ -z "${FENY:-}" ]; then cargo build --release --quiet; fi
feny=${FENY:-target/release/feny}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
gunzip -c "$meshes/dragon.obj.gz" > "$work/dragon.obj"
generated=${GENERATED:-/tmp/feny-generated-meshes}
python3 benches/gen_meshes.py "$generated" > /dev/null
cams=(
  "bunny|$meshes/bunny.obj|-0.017,0.135,0.36|-0.017,0.105,0|30"
  "dragon|$work/dragon.obj|-0.006,0.16,0.40|-0.006,0.125,0|30"
  "sponza|$meshes/crytek-sponza/sponza.obj|-1250,200,40|1000,420,40|60"
  "teapot|$meshes/teapot.obj|3.3,3.9,7.2|0.2,1.35,0|40"
  "soup|$generated/soup.obj|0.5,0.5,2.4|0.5,0.5,0.5|40"
  "terrain|$generated/terrain.obj|0,1.1,2.2|0,0,0|45"
  "thin|$generated/thin.obj|0.5,0.5,2.4|0.5,0.5,0.5|40"
  "huge|$generated/huge.obj|0.5,1.6,2.6|0.5,0.3,0.5|45"
  "instances|$generated/instances.obj|7.5,6,22|7.5,0,7.5|45"
)
only=${ONLY:-}
names=()
for entry in "${cams[@]}"; do
  name=${entry%%|*}
  if [ -z "$only" ] || [[ ",$only," == *",$name,"* ]]; then names+=("$name"); fi
done
rounds=${ROUNDS:-3}
read -r -a prefix <<< "${CHRT:-}"
isa_feny=()
isa_embree=()
case "${ISA:-}" in
  "") ;;
  sse2 | avx2) isa_feny=(--kernel "$ISA"); isa_embree=(--device-config "isa=$ISA") ;;
  *) echo "ISA must be sse2 or avx2, not '$ISA'" >&2; exit 2 ;;
esac
for round in $(seq "$rounds"); do
  for entry in "${cams[@]}"; do
    IFS='|' read -r name mesh eye target vfov <<< "$entry"
    [[ " ${names[*]} " == *" $name "* ]] || continue
    cam=(--width 1920 --height 1080 --eye "$eye" --target "$target" --up 0,1,0 --vfov "$vfov" --threads "$threads" --repeat 5 --build-repeat 3)
    "${prefix[@]}" "$feny" bench "$mesh" "${cam[@]}" "${isa_feny[@]}" > "$work/$name.feny.$round"
    "${prefix[@]}" "$embree" "$mesh" "${cam[@]}" "${isa_embree[@]}" --quality medium --modes single,packet8,occluded1,occluded8 > "$work/$name.embree.$round" 2>/dev/null
  done
done
# Each tracer's best figure over the rounds (fastest build, highest throughput).
python3 - "$work" "$rounds" "$threads" "${names[@]}" <<'PY'
import re, sys, pathlib, platform, statistics
work, rounds, threads = pathlib.Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
names = sys.argv[4:]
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
# every round's figures of each tracer, per mesh (read once, for both tables)
parsed = {name: {t: [lines(work / f"{name}.{t}.{r}") for r in range(1, rounds + 1)] for t in ("feny", "embree")}
          for name in names}
print("| mesh | triangles | build ms (feny / Embree) | bytes/tri | single | packet8 | occluded1 | occluded8 | hits | tsum rel. diff |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for name in names:
    runs = parsed[name]
    best = lambda t, key, field, pick: pick(float(r[key][field]) for r in runs[t])
    f, e = runs["feny"][0], runs["embree"][0]
    bf, be = best("feny", "build", "ms", min), best("embree", "build", "ms", min)
    row = [name, f["mesh"]["triangles"], f'{bf:.1f} / {be:.1f} ({bf / be:.2f}x)',
           f'{float(f["build"]["bytes/tri"]):.1f} / {float(e["build"]["bytes/tri"]):.1f}']
    for mode in ["single", "packet8", "occluded1", "occluded8"]:
        mf, me = best("feny", mode, "Mrays/s", max), best("embree", mode, "Mrays/s", max)
        row.append(f'{mf:.1f} / {me:.1f} ({mf / me:.2f}x)')
    tf, te = float(f["single"]["tsum"]), float(e["single"]["tsum"])
    row += [f'{f["single"]["hits"]} / {e["single"]["hits"]}', f"{abs(tf - te) / te:.1e}"]
    print("| " + " | ".join(row) + " |")
# The same runs as ratios within each round (feny's pass against Embree's right after it, so
# that a change of host speed between rounds cancels): median and range over the rounds.
print()
print("| mesh | build ms ratio | single | packet8 | occluded1 | occluded8 |")
print("|---|---:|---:|---:|---:|---:|")
for name in names:
    runs = parsed[name]
    def ratios(key, field):
        rs = [float(f[key][field]) / float(e[key][field]) for f, e in zip(runs["feny"], runs["embree"])]
        return f"{statistics.median(rs):.2f}x ({min(rs):.2f}-{max(rs):.2f})"
    print("| " + " | ".join([name, ratios("build", "ms")] + [ratios(m, "Mrays/s") for m in ["single", "packet8", "occluded1", "occluded8"]]) + " |")
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.processor())
print(f"\nfeny / Embree 3.13.5 (MEDIUM, coherent); Mrays/s at 1920x1080, best pass of 5 after a warm-up;")
print(f"build: fastest of 3; first table: each tracer's best of {rounds} alternating rounds; second: feny / Embree")
print(f"within each round, median (lowest-highest) over the rounds; {threads} threads on {cpu}.")
PY
