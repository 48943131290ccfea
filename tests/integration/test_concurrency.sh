#!/usr/bin/env bash
# Concurrent clients: parallel uploads and distance queries all answered
# 2xx with consistent results; a full work queue answers 503 with
# Retry-After; a request past its deadline answers 504; the daemon stays up.
. "$(dirname "$0")/lib.sh"
write_conf "workers=2" "queue_size=2" "request_timeout_s=20"
start_daemon

pids=()
slow=()
for i in $(seq 1 8); do jitter "$(data analytic/icosphere_320faces.off)" "$T/m$i.off" "$((100 + i))"; done
for i in $(seq 1 8); do
    curl -s -o "$T/up$i.json" -w '%{http_code}\n' -X POST --data-binary "@$T/m$i.off" "$URL/v1/shapes?label=c" >"$T/code$i" &
    pids+=($!)
done
wait "${pids[@]}"
bad=0
for i in $(seq 1 8); do [ "$(cat "$T/code$i")" = 202 ] || bad=1; done
ok $bad "8 parallel uploads: all 202"
ids=()
for i in $(seq 1 8); do ids+=("$(jq -r .id "$T/up$i.json")"); done
is "$(printf '%s\n' "${ids[@]}" | sort -u | wc -l)" 8 "8 distinct ids"
for id in "${ids[@]}"; do wait_status "$id" ready 120 || bad=1; done
ok $bad "all ready"

# 16 clients x distance queries (a mix of repeats), all 200 and consistent;
# queue_size 2 may answer 503: then the client retries after Retry-After
client() {
    local c=$1 j a b out code tries
    for j in 1 2 3; do
        a=${ids[$(((c + j) % 8))]}
        b=${ids[$(((c * 3 + j + 1) % 8))]}
        for tries in $(seq 1 40); do
            out=$(curl -s -m 60 -D "$T/h$c" -X POST -d "{\"a\":\"$a\",\"b\":\"$b\",\"n\":6}" -w ' %{http_code}' "$URL/v1/distance")
            code=${out##* }
            [ "$code" = 503 ] || break
            echo 503 >>"$T/retries"
            sleep "$(grep -i '^Retry-After:' "$T/h$c" | tr -dc 0-9 | head -c 3)" 2>/dev/null || sleep 1
        done
        echo "$code $a $b $(echo "${out% *}" | jq -r .distance)" >>"$T/results$c"
    done
}
pids=()
for c in $(seq 1 16); do client "$c" & pids+=($!); done
wait "${pids[@]}"
cat "$T"/results* >"$T/all"
is "$(grep -vc '^200 ' "$T/all")" 0 "48 concurrent distance queries: all 200 in the end"
is "$(wc -l <"$T/all")" 48 "48 answers"
# the same pair always has the same distance
is "$(awk '{print $2, $3, $4}' "$T/all" | sort -u | awk '{print $1, $2}' | uniq -d | wc -l)" 0 "each pair has one distance"
diag "503 answers retried: $(cat "$T/retries" 2>/dev/null | wc -l)"

# a full queue: many slow requests at once (exhaustive n = 16)
for c in $(seq 1 8); do
    curl -s -o "$T/slow$c.json" -D "$T/slowh$c" -w '%{http_code}\n' -X POST \
        -d "{\"a\":\"${ids[0]}\",\"b\":\"${ids[$c % 7 + 1]}\",\"n\":16,\"method\":\"exhaustive\"}" \
        "$URL/v1/distance" >"$T/slowcode$c" &
    slow+=($!)
done
sleep 0.5
req GET /v1/health
is "$STATUS" 200 "health answers while the pool is busy"
wait "${slow[@]}"
n503=0
for c in $(seq 1 8); do
    if [ "$(cat "$T/slowcode$c")" = 503 ]; then
        n503=$((n503 + 1))
        cp "$T/slow$c.json" "$T/body"
        cp "$T/slowh$c" "$T/hdrs"
    fi
done
check "a full queue answers 503 ($n503 of 8)" test "$n503" -ge 1
STATUS=503
expect_error 503 overloaded "queue full"
check "503 has Retry-After" test -n "$(header Retry-After)"

stop_daemon
# A pair whose exhaustive d_16 was never computed (the slow phase above only
# pairs ids[0] with others, and may have cached them), and a deadline far
# below any search time, so the answer cannot be a cached 200 or a fast win.
write_conf "workers=1" "request_timeout_s=0.001"
start_daemon
req POST /v1/distance -d "{\"a\":\"${ids[2]}\",\"b\":\"${ids[3]}\",\"n\":16,\"method\":\"exhaustive\"}"
expect_error 504 deadline_exceeded "a search past the deadline"
req GET /v1/health
is "$STATUS" 200 "daemon fine after 504"
check "clean stop" stop_daemon

# max_queued_shapes holds under concurrent uploads: while one large
# eigen-system computes on the only worker (seconds), nothing queued behind
# it can finish, and 8 parallel uploads of new meshes with the limit at 3
# get exactly two 202s (before, the count and the insert were separate
# statements, and a review saw 6 queued)
write_conf "max_queued_shapes=3" "k_max=100" "workers=1"
start_daemon
upload "$(data conte69_32k/lh.midthickness.off)"
is "$STATUS" 202 "a 32k-vertex surface queued"
BIG=$(jbody .id)
wait_status "$BIG" computing 30
ok $? "it is computing"
for i in $(seq 1 8); do jitter "$(data analytic/icosphere_320faces.off)" "$T/q$i.off" "$((200 + i))"; done
pids=()
for i in $(seq 1 8); do
    curl -s -o "$T/q$i.json" -D "$T/qh$i" -w '%{http_code}\n' -X POST --data-binary "@$T/q$i.off" "$URL/v1/shapes" >"$T/qcode$i" &
    pids+=($!)
done
wait "${pids[@]}"
req GET "/v1/shapes/$BIG"
is "$(jbody .status)" computing "the large one still computing after the uploads"
is "$(cat "$T"/qcode* | sort | uniq -c | awk '{printf "%s:%s ", $2, $1}')" "202:2 503:6 " "2 queued, 6 refused with 503"
for i in $(seq 1 8); do
    if [ "$(cat "$T/qcode$i")" = 503 ]; then cp "$T/q$i.json" "$T/body"; cp "$T/qh$i" "$T/hdrs"; fi
done
STATUS=503
expect_error 503 overloaded "a full shape queue"
is "$(jbody .error.message)" "3 shapes are waiting for their eigen-system (max_queued_shapes = 3); retry later" \
    "... says how many and the limit"
check "... with Retry-After" test -n "$(header Retry-After)"
req GET /v1/health
is "$(jbody '.shapes.queued + .shapes.computing')" 3 "health: 3 queued or computing"
check "clean stop" stop_daemon

# a gzip upload is read by a worker whatever its size: with the only worker
# busy and the queue full it is 503, where a small plain upload is read on
# the HTTP thread (202)
# (a database of its own: the one before holds shapes whose background
# work, eigen-systems or folds, could keep the one worker busy)
DB=$T/gz.db
write_conf "workers=1" "queue_size=1" "request_timeout_s=60"
start_daemon
upload "$(data analytic/icosphere_320faces.off)" "name=gz_a"
GA=$(jbody .id)
upload "$(data classic/bob_small.off)" "name=gz_b"
GB=$(jbody .id)
check "two shapes ready" wait_status "$GA" ready 60
check "... both" wait_status "$GB" ready 60
for _ in $(seq 1 200); do # the background work done (folds stored with the eigen-systems)
    req GET /v1/health
    jq -e '.workers_busy == 0 and .queue_depth == 0' "$T/body" >/dev/null && break
    sleep 0.05
done
busy=()
for n in 16 15; do # exhaustive d_16 of this pair: ~5 s on one worker; the second waits in the queue
    curl -s -o /dev/null -X POST -d "{\"a\":\"$GA\",\"b\":\"$GB\",\"n\":$n,\"method\":\"exhaustive\"}" "$URL/v1/distance" &
    busy+=($!)
done
# both taken (one running, one queued), however loaded the machine: a fixed
# sleep let the upload find the queue not yet full (202) under load
full=1
for _ in $(seq 1 200); do
    req GET /v1/health
    jq -e '.workers_busy == 1 and .queue_depth == 1' "$T/body" >/dev/null && { full=0; break; }
    sleep 0.05
done
ok $full "the worker busy and the queue full (GET /v1/health)"
[ $full = 0 ] || diag "health: $(jq -c '{workers_busy, queue_depth, workers}' "$T/body")"
jitter "$(data analytic/icosphere_320faces.off)" "$T/gz.off" 7
gzip -c "$T/gz.off" >"$T/gz.off.gz"
upload "$T/gz.off.gz" "name=gz"
expect_error 503 overloaded "a gzip upload while the worker and the queue are full"
is "$(jbody .error.message)" "the work queue is full; a gzip upload is read by a worker: retry shortly" "... saying why"
upload "$T/gz.off" "name=plain"
is "$STATUS" 202 "... while the same mesh, plain and small, is read at once: 202"
wait "${busy[@]}"
check "clean stop" stop_daemon
unset DB

# max_answers_mb: large answers that clients are slow to read are bounded
# in memory; one alone is always sent
write_conf "max_answers_mb=1" "k_max=60"
start_daemon
upload "$(data conte69_32k/lh.midthickness.off)" "name=ans"
AN=$(jbody .id)
check "a 32k-vertex shape ready" wait_status "$AN" ready 120
# a client that asks for the eigenvectors of 32k values (21 to 101 of them, as this
# database's earlier daemons solved it: 14-66 MB) and reads
# nothing: the kernel buffers a few MB of it, the daemon holds the rest
HP=${URL#http://}
exec 3<>"/dev/tcp/${HP%:*}/${HP##*:}"
printf 'GET /v1/shapes/%s/eigen?vectors=1 HTTP/1.1\r\nHost: %s\r\n\r\n' "$AN" "$HP" >&3
IFS= read -r -t 60 -u 3 line
is "${line%$'\r'}" "HTTP/1.1 200 OK" "the reader's answer is being sent (its status line read, nothing more)"
req GET "/v1/shapes/$AN/eigen?vectors=1"
expect_error 503 overloaded "a second large answer while one is being read slowly"
is "$(jbody .error.message)" "large answers being sent to other clients hold max_answers_mb = 1 MiB; retry shortly" \
    "... says why and the limit"
req GET "/v1/shapes/$AN/eigen?k=3"
is "$STATUS" 200 "... a small answer meanwhile: 200"
exec 3>&- # the reader goes away: its answer is dropped
ok=1
for i in $(seq 1 50); do
    req GET "/v1/shapes/$AN/eigen?vectors=1"
    [ "$STATUS" = 200 ] && { ok=0; break; }
    sleep 0.1
done
ok $ok "once the slow reader is gone, the large answer is sent (200)"
check "... whole" jq -e '(.eigenvectors | length) == (.eigenvalues | length) and (.eigenvectors[-1] | length) == .vertices' "$T/body"
check "clean stop" stop_daemon
done_testing
