#!/usr/bin/env bash
# POST/GET/DELETE /v1/jobs: a matrix job by ids and by label, its progress,
# the symmetric matrix equal to /v1/distance, cancel, errors, and a job that
# survives kill -9 and resumes after a restart.
. "$(dirname "$0")/lib.sh"
write_conf "max_job_shapes=4"
start_daemon

ids=()
for f in analytic/icosphere_320faces.off classic/bob_small.off classic/sphere_small.off; do
    upload "$(data $f)" "label=set1"
    ids+=("$(jbody .id)")
done
for id in "${ids[@]}"; do check "ready ${id:0:8}" wait_status "$id" ready 120; done
LIST=$(printf '"%s",' "${ids[@]}")
LIST="[${LIST%,}]"

req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":6}"
is "$STATUS" 202 "job accepted"
J=$(jbody .id)
is "${#J}" 32 "job id: 32 hex digits"
is "$(header Location)" "/v1/jobs/$J" "Location"
is "$(jbody .progress.total)" 3 "3 pairs"
check "job finishes" wait_job "$J" done 120
req GET "/v1/jobs/$J"
is "$(jbody .progress.done)" 3 "all pairs done"
is "$(jbody .progress.remaining_s)" 0 "nothing remaining"
is "$(jbody .progress.computed)" 3 "the job computed its 3 pairs"
# the recent rate behind remaining_s: a weighted mean of the 3 pairs'
# seconds, so positive and at most their sum
check "recent rate recorded (schema 004)" \
    test "$(sqlite3 "$T/db" "SELECT rate_s > 0 AND rate_s <= compute_s FROM jobs WHERE id = '$J'")" = 1
check "elapsed recorded" jq -e '.progress.elapsed_s >= 0' "$T/body"
is "$(jbody '.ids | length')" 3 "ids in the result"
check "3 x 3 matrix" jq -e '.matrix | length == 3 and all(.[]; length == 3)' "$T/body"
check "zero diagonal" jq -e '[range(0;3) as $i | .matrix[$i][$i]] == [0,0,0]' "$T/body"
check "symmetric" jq -e '[range(0;3) as $i | range(0;3) as $j | .matrix[$i][$j] == .matrix[$j][$i]] | all' "$T/body"
cp "$T/body" "$T/job.json"
same_as_distance() { # same_as_distance CACHED MSG: every pair's /v1/distance is the matrix entry
    local i j bad=0
    for i in 0 1 2; do for j in 0 1 2; do
        [ "$i" -lt "$j" ] || continue
        req POST /v1/distance -d "{\"a\":\"${ids[$i]}\",\"b\":\"${ids[$j]}\",\"n\":6}"
        [ "$(jbody .cached)" = "$1" ] || bad=1
        [ "$(jbody .distance)" = "$(jq -r ".matrix[$i][$j]" "$T/job.json")" ] || bad=1
    done; done
    ok $bad "$2"
}
same_as_distance true "matrix entries are the (cached) /v1/distance values"
# A job keeps its row shape's hierarchy (sl2_index) over the row; a
# distance computed afresh, which builds its own, gives the same bits.
sqlite3 "$T/db" "DELETE FROM distances WHERE n = 6"
same_as_distance false "matrix entries equal /v1/distance computed afresh (without the row's index)"

# The pairs of a job run side by side on job_threads threads (the default
# above: one per CPU): 3 threads (one per pair, more than the CPUs) and 1
# thread compute the same bits, each without the other's cached values.
mats=()
for t in 3 1; do
    stop_daemon
    write_conf "max_job_shapes=4" "job_threads=$t"
    start_daemon
    sqlite3 "$T/db" "DELETE FROM distances WHERE n = 7"
    req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":7}"
    Jt=$(jbody .id)
    check "job_threads=$t: job finishes" wait_job "$Jt" done 120
    req GET "/v1/jobs/$Jt"
    is "$(jbody .progress.computed)" 3 "job_threads=$t: computed its 3 pairs"
    check "job_threads=$t: recent rate recorded, positive, at most the seconds in all" \
        test "$(sqlite3 "$T/db" "SELECT rate_s > 0 AND rate_s <= compute_s FROM jobs WHERE id = '$Jt'")" = 1
    mats+=("$(jq -c .matrix "$T/body")")
done
is "${mats[0]}" "${mats[1]}" "job_threads 3 and 1: the same matrix"
check "n = 7 differs from n = 6 (the matrices are not trivially equal)" \
    jq -e --argjson m "${mats[0]}" '.matrix != $m' "$T/job.json"
stop_daemon
write_conf "max_job_shapes=4"
start_daemon

# nearest from the last shape finds every pair in the cache (the job stored
# them as (earlier, later): the reverse pairs count)
req POST /v1/nearest -d "{\"shape\":\"${ids[2]}\",\"k\":2,\"n\":6}"
is "$(jbody .computed)" 0 "nearest after the job computes nothing"
check "nearest after the job: the matrix row, sorted" jq -e --slurpfile f "$T/job.json" '[.results[].distance] == ([$f[0].matrix[2][0], $f[0].matrix[2][1]] | sort)' "$T/body"

req POST /v1/jobs -d '{"type":"matrix","label":"set1","n":6}'
is "$STATUS" 202 "job by label"
J2=$(jbody .id)
check "label job finishes" wait_job "$J2" done 60
req GET "/v1/jobs/$J2"
check "same matrix by label" jq -e --slurpfile f "$T/job.json" '.matrix == $f[0].matrix and .ids == $f[0].ids' "$T/body"
is "$(jbody .progress.computed)" 0 "the label job took every pair from the cache"

req DELETE "/v1/jobs/$J"
expect_error 409 job_finished "cancel a finished job"
req DELETE /v1/jobs/0123456789abcdef0123456789abcdef
expect_error 404 not_found "cancel an unknown job"
req GET /v1/jobs/0123456789abcdef0123456789abcdef
expect_error 404 not_found "unknown job"
req POST /v1/jobs -d "{\"type\":\"tree\",\"shapes\":$LIST}"
expect_error 400 bad_parameter "unknown job type"
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"label\":\"set1\"}"
expect_error 400 bad_parameter "both shapes and label"
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"${ids[0]}\",\"${ids[0]}\"]}"
expect_error 400 bad_parameter "repeated shape"
req POST /v1/jobs -d '{"type":"matrix","label":"nothing"}'
expect_error 400 bad_parameter "label with no shapes"
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"${ids[0]}\",\"ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff\"]}"
expect_error 404 not_found "unknown shape in a job"
is "$(jbody .error.where)" "shapes[1]" "where names the list entry"
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":30}"
expect_error 400 bad_parameter "n > k_max"
# a shape with fewer eigenfunctions than n is refused when the job is
# submitted (it would fail at its first pair), ready or not yet computed
upload "$(testdata valid/cube_quads.off)" "name=cube"
CUBE=$(jbody .id)
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"${ids[0]}\",\"$CUBE\"],\"n\":8}"
expect_error 400 bad_parameter "a job with a shape too small for n"
is "$(jbody .error.where)" "shapes[1]" "where names the small shape"
check "the message says what it holds" jq -e '.error.message | contains("(cube)") and contains("6 eigenfunctions") and contains("use n <= 6")' "$T/body"
check "cube ready" wait_status "$CUBE" ready 60
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"${ids[0]}\",\"$CUBE\"],\"n\":8}"
expect_error 400 bad_parameter "the same once the cube is ready"
five=$(printf '"%064x",' 1 2 3 4 5)
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[${five%,}]}"
expect_error 413 job_too_large "more than max_job_shapes"

# cancel: DELETE right after POST finds the job queued or running
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":12,\"method\":\"exhaustive\"}"
J3=$(jbody .id)
req DELETE "/v1/jobs/$J3"
is "$STATUS" 200 "cancel a queued or running job"
is "$(jbody .status)" canceled "status canceled"
sleep 0.5
req GET "/v1/jobs/$J3"
is "$(jbody .status)" canceled "stays canceled"
# canceled while running: the run so far counts into elapsed_s, which then stays
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":12,\"method\":\"exhaustive\"}"
J5=$(jbody .id)
check "job running" wait_job "$J5" running 30
sleep 0.6
req DELETE "/v1/jobs/$J5"
is "$(jbody .status)" canceled "canceled while running"
E5=$(jbody .progress.elapsed_s)
check "elapsed_s of a job canceled while running counts its run (>= 0.5 s): $E5" jq -e '.progress.elapsed_s >= 0.5' "$T/body"
sleep 0.3
req GET "/v1/jobs/$J5"
is "$(jbody .progress.elapsed_s)" "$E5" "and does not grow after the cancel"
req GET "/v1/jobs/$J5/mds"
expect_error 409 job_not_done "mds of a canceled job"
check "the message says it will not finish" jq -e '.error.message | contains("canceled") and contains("will not finish")' "$T/body"

# the list: summaries, newest first, filter, pages
req GET /v1/jobs
is "$STATUS" 200 "list jobs"
check "newest first: J5, J3, ..., the first job last" jq -e --arg a "$J5" --arg b "$J3" --arg c "$J" \
    '.jobs[0].id == $a and .jobs[1].id == $b and .jobs[-1].id == $c and .count == (.jobs | length)' "$T/body"
check "summaries: status and progress, no matrix" jq -e 'all(.jobs[]; has("status") and has("progress") and (has("matrix") | not))' "$T/body"
req GET "/v1/jobs?status=canceled"
check "status filter" jq -e --arg a "$J5" --arg b "$J3" '[.jobs[].id] == [$a, $b] and all(.jobs[]; .status == "canceled")' "$T/body"
req GET "/v1/jobs?limit=1"
P1=$(jbody '.jobs[0].id')
CUR=$(jbody .next_cursor)
req GET "/v1/jobs?limit=1&cursor=$CUR"
check "the next page holds the next job" jq -e --arg p "$P1" --arg b "$J3" '.jobs[0].id != $p and .jobs[0].id == $b' "$T/body"
req GET "/v1/jobs?status=sleeping"
expect_error 400 bad_parameter "unknown status filter"

# a job accepted (202) survives kill -9 at once and resumes after a restart
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":$LIST,\"n\":9,\"method\":\"exhaustive\"}"
J4=$(jbody .id)
kill9_daemon
start_daemon
req GET "/v1/jobs/$J4"
is "$STATUS" 200 "job still there after kill -9"
check "job resumes and finishes" wait_job "$J4" done 180
req GET "/v1/jobs/$J4"
check "resumed job has a full matrix" jq -e '(.matrix | length) == 3 and .progress.done == 3' "$T/body"
req GET "/v1/jobs/$J3"
is "$(jbody .status)" canceled "canceled job stays canceled after restart"

# progress never goes backwards over a restart: the resumed run walks the
# pairs from the start (the earlier ones from the cache)
upload "$(data analytic/icosphere_80faces.off)" "label=set1"
ids+=("$(jbody .id)")
check "fourth shape ready" wait_status "${ids[3]}" ready 60
L4=$(printf '"%s",' "${ids[@]}")
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[${L4%,}],\"n\":12,\"method\":\"exhaustive\"}"
J6=$(jbody .id)
d1=0
for _ in $(seq 1 300); do
    d1=$(curl -s "$URL/v1/jobs/$J6" | jq -r .progress.done)
    [ "$d1" -ge 2 ] && break
    sleep 0.05
done
check "the job got 2 or more of its 6 pairs done ($d1)" test "$d1" -ge 2
stop_daemon
start_daemon
low=""
for _ in $(seq 1 40); do
    d=$(curl -s "$URL/v1/jobs/$J6" | jq -r .progress.done)
    case $d in '' | *[!0-9]*) continue ;; esac # a poll that failed proves nothing
    if [ -z "$low" ] || [ "$d" -lt "$low" ]; then low=$d; fi
    sleep 0.05
done
check "after the restart done stays at or above $d1 (lowest seen: ${low:-none})" test -n "$low" -a "${low:-0}" -ge "$d1"
check "the job finishes" wait_job "$J6" done 120
req GET "/v1/jobs/$J6"
check "with 6 of 6 pairs done, computed at most 6" jq -e '.progress.done == 6 and .progress.computed <= 6' "$T/body"
# a shape deleted while a job runs fails the job with not_found, also when
# it is the row being worked through (its data held for the row) and the
# pairs that need it started before the delete
jitter "$(data analytic/icosphere_320faces.off)" "$T/row.off" 7
upload "$T/row.off" "name=row"
ROW=$(jbody .id)
check "row shape ready" wait_status "$ROW" ready 60
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"$ROW\",\"${ids[1]}\",\"${ids[2]}\"],\"n\":12,\"method\":\"exhaustive\"}"
J7=$(jbody .id)
check "job running" wait_job "$J7" running 30
sleep 0.3
req DELETE "/v1/shapes/$ROW"
is "$STATUS" 200 "the row shape deleted while the job runs"
for _ in $(seq 1 600); do
    s=$(curl -s "$URL/v1/jobs/$J7" | jq -r .status)
    [ "$s" = running ] || [ "$s" = queued ] || break
    sleep 0.1
done
req GET "/v1/jobs/$J7"
check "the job fails with not_found naming the shape, not done with its row: $(jq -c .error "$T/body")" \
    jq -e --arg r "$ROW" '.status == "failed" and .error.code == "not_found" and (.error.message | contains($r))' "$T/body"
done_testing
