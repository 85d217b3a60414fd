#!/usr/bin/env bash
# Runs a command and reports how far its disk use on / rose above the start, at the peak and at the end
# (a `df` sample every 0.3 s). Usage: tools/disk_peak.sh podman build -t optima:latest .
set -uo pipefail
used() { df -B1M --output=used / | tail -1; }
start=$(used); peak=$start
"$@" & pid=$!
while kill -0 "$pid" 2>/dev/null; do now=$(used); (( now > peak )) && peak=$now; sleep 0.3; done
wait "$pid"; rc=$?
echo "disk_peak: exit $rc, peak $((peak - start)) MB above the start, $(( $(used) - start )) MB at the end" >&2
exit "$rc"
