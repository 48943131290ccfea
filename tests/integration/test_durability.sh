#!/usr/bin/env bash
# Durability: a clean restart keeps shapes, eigen-systems and the distance
# cache; kill -9 in the middle of an ingest loses no upload that was
# answered 2xx, queued eigen work resumes, PRAGMA integrity_check stays ok.
. "$(dirname "$0")/lib.sh"
write_conf
start_daemon

upload "$(data analytic/icosphere_320faces.off)" "name=ico"
A=$(jbody .id)
upload "$(data classic/bob_small.off)" "name=bob"
B=$(jbody .id)
check "a ready" wait_status "$A" ready 60
check "b ready" wait_status "$B" ready 60
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":6}"
D=$(jbody .distance)
check "clean stop" stop_daemon
start_daemon
req GET "/v1/shapes/$A"
is "$(jbody .status)" ready "after restart: shape still ready"
is "$(jbody .name)" ico "after restart: name kept"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":6}"
is "$(jbody .cached)" true "after restart: distance served from the cache"
is "$(jbody .distance)" "$D" "after restart: same distance"

# kill -9 while an eigen-system is being computed: it is redone after restart
upload "$(data analytic/icosphere_5120faces.off)" "name=big"
BIG=$(jbody .id)
is "$STATUS" 202 "big upload accepted"
kill9_daemon
start_daemon
check "interrupted eigen-system resumes and finishes" wait_status "$BIG" ready 180

# kill -9 during an ingest, three times at different moments
for i in $(seq 1 18); do jitter "$(data classic/bob_small.off)" "$T/m$i.off" "$i"; done
lost=0
total_acked=0
for round in 1 2 3; do
    : >"$T/acked"
    (
        for i in $(seq 1 18); do
            out=$(curl -s -m 20 -o - -w ' %{http_code}' -X POST --data-binary "@$T/m$i.off" "$URL/v1/shapes?name=m$i" 2>/dev/null)
            code=${out##* }
            case "$code" in 200 | 202) echo "$out" | jq -r .id 2>/dev/null >>"$T/acked" ;; esac
        done
    ) &
    loader=$!
    sleep "0.$((round * 2))"
    kill9_daemon
    wait "$loader"
    start_daemon
    n=$(wc -l <"$T/acked")
    total_acked=$((total_acked + n))
    while read -r id; do
        [ -n "$id" ] || continue
        s=$(curl -s "$URL/v1/shapes/$id" | jq -r .status)
        case "$s" in queued | computing | ready) ;; *) lost=$((lost + 1)); diag "round $round: acknowledged $id is $s" ;; esac
    done <"$T/acked"
    diag "round $round: $n uploads acknowledged before kill -9"
done
is "$lost" 0 "no acknowledged upload lost across 3 kill -9 ($total_acked acknowledged)"
check "some uploads were acknowledged" test "$total_acked" -gt 0
# queued work finishes; every mesh can be uploaded (200 if it was stored already)
bad=0
for i in $(seq 1 18); do
    upload "$T/m$i.off" "name=m$i"
    case "$STATUS" in 200 | 202) ;; *) bad=1 ;; esac
done
ok $bad "after the kills every upload succeeds"
req GET "/v1/shapes?limit=100"
ids=$(jbody '.shapes[].id')
notready=0
for id in $ids; do wait_status "$id" ready 120 || notready=$((notready + 1)); done
is "$notready" 0 "every stored shape ends ready (queued eigen work resumed)"
is "$(jbody '.shapes | length')" 21 "21 shapes stored (3 + 18)"
check "stop" stop_daemon
is "$(sqlite3 "$T/db" 'PRAGMA integrity_check')" ok "PRAGMA integrity_check ok"
is "$(sqlite3 "$T/db" 'PRAGMA journal_mode')" wal "still WAL"
done_testing
