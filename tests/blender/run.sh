#!/usr/bin/env bash
# The BVH export checked in a real client: Blender's own importer reads poses of several CMU
# subjects and one clip exported by `kamae-builder bvh`, and every joint of every frame lands
# within 1 mm of where `--joints-json` puts it (tests/blender/check_bvh.py). Then a reference
# moved by 2 mm at one joint of one frame must make the check fail, so that the check is known
# to be able to fail.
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
