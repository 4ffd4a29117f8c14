#!/bin/sh
# Regenerates NAME.rs274.txt, LinuxCNC's canonical output for each expr-*.ngc and
# flow-*.ngc here, with the rs274 interpreter extracted under $CORNERPLAN_RS274_ROOT
# (default /opt/rs274; see .ci/run). The lines kept are the motion calls and messages.
set -eu
root=${CORNERPLAN_RS274_ROOT:-/opt/rs274}
here=$(cd "$(dirname "$0")" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf 'T1 P1 Z0 D0\n' > "$tmp/tool.tbl"
for prog in "$here"/expr-*.ngc "$here"/flow-*.ngc; do
    : > "$tmp/params.var"
    out="${prog%.ngc}.rs274.txt"
    (cd "$here" && LD_LIBRARY_PATH="$root/usr/lib:$root/usr/lib/x86_64-linux-gnu" \
        "$root/usr/bin/rs274" -t "$tmp/tool.tbl" -v "$tmp/params.var" -g "$prog" "$tmp/out.txt" \
        > /dev/null 2>&1) || { echo "rs274 rejected $prog" >&2; exit 1; }
    grep -E 'STRAIGHT_TRAVERSE|STRAIGHT_FEED|ARC_FEED|MESSAGE' "$tmp/out.txt" \
        | sed -E 's/^ *[0-9]+ N\.\.\.\.\. //' > "$out"
done
