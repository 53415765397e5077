#!/usr/bin/env bash
# The BVH export checked in a real client: Blender's own importer reads poses of several CMU
# subjects and one clip exported by `kamae-builder bvh`, and every joint of every frame lands
# within 1 mm of where `--joints-json` puts it (tests/blender/check_bvh.py). The same files are
# built back into a Kamae database (BVH import, the built-in map of Kamae's exports) and give
# the same joints within 2 mm. Then a reference moved by 2 mm at one joint of one frame must
# make the Blender check fail, so that the check is known to be able to fail.
#
#   bash tests/blender/run.sh                       (from anywhere; needs `blender` on PATH)
#   KAMAE_BUILDER=target/release/kamae-builder bash tests/blender/run.sh
#
# Uses the embedded default database (assets/default.kamae) and the builder binary in
# KAMAE_BUILDER (default target/debug/kamae-builder, built if missing).
set -euo pipefail
cd "$(dirname "$0")/../.."
builder=${KAMAE_BUILDER:-target/debug/kamae-builder}
if [ ! -x "$builder" ]; then
  cargo build -q -p kamae-builder
  builder=target/debug/kamae-builder
fi
command -v blender >/dev/null || { echo "blender is not installed (apt-get install blender)" >&2; exit 1; }
db=assets/default.kamae
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The middle pose of the first trial of six subjects spread over the database.
poses=$("$builder" dump "$db" | python3 -c '
import json, sys
first = {}
for line in sys.stdin:
    p = json.loads(line)
    s = p["source"]
    first.setdefault(s["subject"], {}).setdefault(s["trial"], []).append(p["pose"])
subjects = sorted(first, key=lambda s: int(s) if s.isdigit() else 10**9)
picked = [subjects[round(i * (len(subjects) - 1) / 5)] for i in range(6)]
for s in picked:
    trial = sorted(first[s])[0]
    ids = first[s][trial]
    print(ids[len(ids) // 2])
')
# Blender's exit code is the check's; its chatter is left out unless something goes wrong.
blender_run() {
  local rc=0
  blender -b --factory-startup -noaudio --python-exit-code 1 \
    --python tests/blender/check_bvh.py -- "$@" >"$work/blender.log" 2>&1 || rc=$?
  if grep -qE '^(ok|MISS|blender check)' "$work/blender.log"; then
    grep -E '^(ok|MISS|blender check)' "$work/blender.log"
  else
    cat "$work/blender.log"
  fi
  return "$rc"
}

pairs=()
for pose in $poses; do
  "$builder" bvh "$db" --pose "$pose" --output "$work/pose-$pose.bvh" --joints-json "$work/pose-$pose.json" 2>/dev/null
  pairs+=("$work/pose-$pose.bvh" "$work/pose-$pose.json")
done
clip_pose=$(echo "$poses" | sed -n 3p)
"$builder" bvh "$db" --pose "$clip_pose" --clip-seconds 2 --output "$work/clip.bvh" --joints-json "$work/clip.json"
pairs+=("$work/clip.bvh" "$work/clip.json")
echo "poses of six subjects: $(echo $poses); a clip of 2 s either side of pose $clip_pose"
blender_run "${pairs[@]}"

# The exported files read back into Kamae: `build` takes them with its built-in map of Kamae's
# own exports, and every frame's ten joints (as `dump` writes them: whole millimetres, pelvis at
# the origin, facing +z) lie within 2 mm of the reference (the file's quantisation and dump's
# rounding are half a millimetre each).
mkdir -p "$work/reimport"
for pose in $poses; do cp "$work/pose-$pose.bvh" "$work/reimport/pose$pose.bvh"; done
cp "$work/clip.bvh" "$work/reimport/clip.bvh"
"$builder" build --input "$work/reimport" --output "$work/reimport.kamae" --stride 1 >/dev/null
"$builder" dump "$work/reimport.kamae" > "$work/reimport.jsonl"
python3 - "$work" $poses <<'PY'
import json, math, sys
work, poses = sys.argv[1], sys.argv[2:]
lines = [json.loads(l) for l in open(f"{work}/reimport.jsonl")]
by_subject = {}
for l in lines:
    by_subject.setdefault(l["source"]["subject"], []).append(l)
worst, where, frames = 0.0, None, 0
for name, subject in [(f"pose-{p}", f"pose{p}") for p in poses] + [("clip", "clip")]:
    ref = json.load(open(f"{work}/{name}.json"))["frames"]
    got = sorted(by_subject.get(subject, []), key=lambda l: l["source"]["frame"])
    if len(got) != len(ref):
        sys.exit(f"{name}: {len(got)} frames read back, {len(ref)} exported")
    for i, (r, g) in enumerate(zip(ref, got)):
        # The reference of a clip frame is placed by the middle frame; dump's by its own pelvis
        # and facing: compare with both pelvises at the origin, after the best turn about y.
        def centred(joints):
            p = joints["pelvis"]
            return {k: [v[0] - p[0], v[1] - p[1], v[2] - p[2]] for k, v in joints.items()}
        a, b = centred(r["joints"]), centred(g["joints"])
        # Best turn about y taking a onto b (both pelvis-centred).
        re = sum(a[k][0] * b[k][0] + a[k][2] * b[k][2] for k in a)
        im = sum(a[k][2] * b[k][0] - a[k][0] * b[k][2] for k in a)
        n = math.hypot(re, im) or 1.0
        c, s = re / n, im / n
        for k in a:
            x, y, z = a[k]
            t = (x * c + z * s, y, z * c - x * s)
            d = 1000 * math.dist(t, b[k])
            if d > worst:
                worst, where = d, f"{name} frame {i} {k}"
        frames += 1
print(f"read back into Kamae: {frames} frames x 10 joints, worst {worst:.2f} mm ({where})")
sys.exit(1 if worst > 2.0 else 0)
PY

# A wrong expectation must fail: the left wrist of the clip's fifth frame moved by 2 mm.
python3 - "$work/clip.json" "$work/wrong.json" <<'PY'
import json, sys
ref = json.load(open(sys.argv[1]))
ref["frames"][4]["joints"]["left_wrist"][0] += 0.002
json.dump(ref, open(sys.argv[2], "w"))
PY
if blender_run "$work/clip.bvh" "$work/wrong.json"; then
  echo "the Blender check passed a reference that is 2 mm off: it cannot fail" >&2
  exit 1
fi
echo "a reference 2 mm off fails the check, as it must"
