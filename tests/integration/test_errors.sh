#!/usr/bin/env bash
# health, metrics, and the generic errors every endpoint shares: 404, 405,
# 413, 415, 400 (malformed JSON, duplicate keys, unknown fields and query
# parameters), each in the one error envelope with the request id.
. "$(dirname "$0")/lib.sh"
for h in -h --help; do
    "$SPECL2D" $h >"$T/usage" 2>&1
    is "$?" 0 "specl2d $h: exit 0"
    check "specl2d $h: prints the usage" grep -q "^usage: specl2d" "$T/usage"
done
"$SPECL2D" -x >/dev/null 2>&1
is "$?" 2 "specl2d -x: usage error, exit 2"

write_conf "max_body_bytes=200000"
start_daemon

is "$(head -1 "$T/stdout")" "listening on 127.0.0.1:$PORT" "first stdout line names the chosen port"
check "port is not 0" test "$PORT" -gt 0

req GET /v1/health
is "$STATUS" 200 "health 200"
is "$(jbody .status)" ok "health status ok"
is "$(jbody .schema_version)" 6 "schema version 6"
is "$(jbody .k_max)" 20 "k_max from the config"
is "$(header Content-Type)" application/json "health is JSON"
check "X-Request-Id present" test -n "$(header X-Request-Id)"

check "Vary: Accept and Cache-Control: no-store on every answer" \
    test "$(header Vary)|$(header Cache-Control)" = "Accept|no-store"
# a tracer's X-Request-Id is the request's id; one outside [A-Za-z0-9._:-]{1,64} is replaced
req GET /v1/nope -H 'X-Request-Id: trace-42.a:b_c'
is "$(header X-Request-Id)|$(jbody .error.request_id)" "trace-42.a:b_c|trace-42.a:b_c" "a client's X-Request-Id is kept, in the header and the envelope"
req GET /v1/nope -H 'X-Request-Id: bad id!'
check "... one with a space or '!' is replaced by specl2d's own" \
    test "$(header X-Request-Id)" != "bad id!" -a "$(header X-Request-Id)" = "$(jbody .error.request_id)"
req GET "/v1/shapes?limit"
expect_error 400 bad_parameter "a query parameter without a value (?limit)"
is "$(jbody .error.message)" "query parameter 'limit' has no value; write limit=VALUE (or leave it out for its default)" "... saying how to write it"
# raw requests: framing a proxy could read otherwise is refused at once and the
# connection closed; OPTIONS *, the absolute form, Host
raw() { # raw 'REQUEST WITH \r\n ESCAPES': the bytes the server sent back until it closed (3 s at most)
    python3 - "$PORT" "$1" <<'PY'
import socket, sys, time
s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=3)
s.sendall(sys.argv[2].encode().decode('unicode_escape').encode('latin1'))
out = b''
try:
    while True:
        b = s.recv(65536)
        if not b:
            out += b'<EOF>'
            break
        out += b
except socket.timeout:
    out += b'<TIMEOUT>'
sys.stdout.write(out.decode('latin1'))
PY
}
out=$(raw 'POST /v1/distance HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\nContent-Length: 5\r\n\r\n{}GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n')
check "two Content-Lengths that differ: 400 bad_request, closed, the bytes after them not served" \
    bash -c '[ "$(grep -c "^HTTP/1.1" <<<"$1")" = 1 ] && grep -q "^HTTP/1.1 400" <<<"$1" && grep -q "^Connection: close" <<<"$1" && grep -q "\"code\":\"bad_request\",\"message\":\"the request has 2 Content-Length headers that differ; send one\"" <<<"$1" && grep -q "<EOF>$" <<<"$1"' _ "$out"
out=$(raw 'POST /v1/distance HTTP/1.1\r\nHost: x\r\nContent-Length: 4\r\nTransfer-Encoding: chunked\r\n\r\n0\r\n\r\nGET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n')
check "Content-Length beside Transfer-Encoding: 400, closed, one answer" \
    bash -c '[ "$(grep -c "^HTTP/1.1" <<<"$1")" = 1 ] && grep -q "^HTTP/1.1 400" <<<"$1" && grep -q "both Content-Length and Transfer-Encoding" <<<"$1" && grep -q "<EOF>$" <<<"$1"' _ "$out"
out=$(raw 'POST /v1/distance HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip\r\n\r\n{}')
check "Transfer-Encoding gzip: 501 not_implemented at once (it hung until connection_timeout_s), closed" \
    bash -c 'grep -q "^HTTP/1.1 501" <<<"$1" && grep -q "\"code\":\"not_implemented\"" <<<"$1" && grep -q "<EOF>$" <<<"$1"' _ "$out"
# what needs only the headers (query parameters, Content-Type) is answered before the body,
# without "100 Continue": a client does not upload 150 kB to hear 400 or 415
out=$(raw 'POST /v1/nearest?bogus=1&k=1 HTTP/1.1\r\nHost: x\r\nContent-Length: 150000\r\nExpect: 100-continue\r\n\r\n')
check "an unknown query parameter with Expect: 100-continue: 400 unknown_parameter, no 100 Continue" \
    bash -c 'head -1 <<<"$1" | grep -q "^HTTP/1.1 400" && ! grep -q "100 Continue" <<<"$1" && grep -q "\"code\":\"unknown_parameter\"" <<<"$1"' _ "$out"
out=$(raw 'POST /v1/distance HTTP/1.1\r\nHost: x\r\nContent-Type: application/xml\r\nContent-Length: 150000\r\nExpect: 100-continue\r\n\r\n')
check "a JSON endpoint's body typed application/xml with Expect: 100-continue: 415 first" \
    bash -c 'head -1 <<<"$1" | grep -q "^HTTP/1.1 415" && ! grep -q "100 Continue" <<<"$1"' _ "$out"
out=$(raw 'POST /v1/shapes HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=x\r\nContent-Length: 150000\r\nExpect: 100-continue\r\n\r\n')
check "a form upload with Expect: 100-continue: 415 first" \
    bash -c 'head -1 <<<"$1" | grep -q "^HTTP/1.1 415" && ! grep -q "100 Continue" <<<"$1"' _ "$out"
out=$(raw 'GET /v1/health HTTP/1.1\r\n\r\n')
check "HTTP/1.1 without Host: 400" bash -c 'grep -q "^HTTP/1.1 400" <<<"$1" && grep -q "needs a Host header" <<<"$1"' _ "$out"
out=$(raw 'OPTIONS * HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n')
check "OPTIONS *: 204 with the server's methods" \
    bash -c 'grep -q "^HTTP/1.1 204" <<<"$1" && grep -q "^Allow: GET, HEAD, POST, PATCH, DELETE, OPTIONS" <<<"$1"' _ "$out"
out=$(raw 'GET http://x/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n')
check "a target in absolute form is routed by its path: 200" bash -c 'grep -q "^HTTP/1.1 200" <<<"$1" && grep -q "\"status\":\"ok\"" <<<"$1"' _ "$out"

req GET /v1/nope
expect_error 404 not_found "unknown path"
req GET /v1/shapes/
expect_error 404 not_found "trailing slash"
req PUT /v1/shapes
expect_error 405 method_not_allowed "PUT /v1/shapes"
is "$(header Allow)" "POST, GET, HEAD, OPTIONS" "Allow lists the methods, HEAD and OPTIONS"
req POST /v1/health
expect_error 405 method_not_allowed "POST /v1/health"
is "$(header Allow)" "GET, HEAD, OPTIONS" "Allow: GET, HEAD, OPTIONS"
# HEAD wherever GET works: GET's status and headers, no body
head_req() { # head_req PATH: HEAD; sets STATUS and $T/hdrs
    STATUS=$(curl -s -m 10 -I -o /dev/null -D "$T/hdrs" -w '%{http_code}' "$URL$1")
}
req GET /v1/health
GLEN=$(header Content-Length)
head_req /v1/health
is "$STATUS" 200 "HEAD /v1/health: 200"
is "$(header Content-Length)" "$GLEN" "... with GET's Content-Length"
is "$(header Content-Type)" application/json "... and Content-Type"
BYTES=$(curl -s -m 10 -I "$URL/v1/health" -w '%{size_download}' -o /dev/null)
is "$BYTES" 0 "... and no body"
head_req /v1/shapes
is "$STATUS" 200 "HEAD /v1/shapes: 200"
head_req /metrics
is "$STATUS" 200 "HEAD /metrics: 200"
head_req /v1/shapes/0000000000000000000000000000000000000000000000000000000000000000
is "$STATUS" 404 "HEAD of an unknown shape: 404, as GET"
head_req /v1/distance
is "$STATUS" 405 "HEAD of a POST-only path: 405"
is "$(header Allow)" "POST, OPTIONS" "... Allow: POST, OPTIONS"
# OPTIONS: 204 and Allow, no body
STATUS=$(curl -s -m 10 -X OPTIONS -o "$T/body" -D "$T/hdrs" -w '%{http_code}' "$URL/v1/shapes/0123")
is "$STATUS" 204 "OPTIONS /v1/shapes/ID: 204"
is "$(header Allow)" "GET, HEAD, DELETE, PATCH, OPTIONS" "... Allow: GET, HEAD, DELETE, PATCH, OPTIONS"
is "$(wc -c <"$T/body")" 0 "... no body"
req OPTIONS /v1/nope
expect_error 404 not_found "OPTIONS of an unknown path: 404"
req PATCH /v1/jobs/0123456789abcdef0123456789abcdef
expect_error 405 method_not_allowed "PATCH a job"

head -c 300000 /dev/zero >"$T/big"
req POST /v1/shapes --data-binary "@$T/big"
expect_error 413 payload_too_large "body over max_body_bytes (Content-Length)"
req POST /v1/shapes -H "Transfer-Encoding: chunked" --data-binary "@$T/big"
expect_error 413 payload_too_large "chunked body over max_body_bytes"
req GET /v1/health
is "$STATUS" 200 "daemon fine after 413s"

req POST /v1/distance -d '{"a": '
expect_error 400 bad_json "truncated JSON"
check "JSON error names line and column" grep -q "line 1 column" <<<"$(jbody .error.where)"
req POST /v1/distance -d '{"a":"x\u0000y","b":"y"}'
expect_error 400 bad_json "a NUL escape in a JSON string"
is "$(jbody .error.message)" 'a string in the body holds \u0000 (a NUL byte), which no field takes; remove it' \
    "... said in user terms (not jansson's JSON_ALLOW_NUL)"
req POST /v1/distance -d '{"a":"x","a":"y"}'
expect_error 400 bad_json "duplicate keys"
req POST /v1/distance -d '{"a":"x","b":"y","nn":3}'
expect_error 400 unknown_field "unknown field"
is "$(jbody .error.where)" nn "where names the field"
req POST /v1/distance -d '[1,2]'
expect_error 400 bad_json "JSON array instead of object"
req POST /v1/distance -d ''
expect_error 400 empty_body "empty body on a JSON endpoint"
req POST /v1/jobs -H "Content-Type: application/json" --data-binary @/dev/null
expect_error 400 empty_body "empty body on jobs"
req POST /v1/distance -d '{"b":"00"}'
expect_error 400 missing_field "missing a"
req GET "/v1/shapes?colour=red"
expect_error 400 unknown_parameter "unknown query parameter"
is "$(jbody .error.where)" colour "where names the parameter"
req GET "/v1/shapes?limit=2&limit=3"
expect_error 400 bad_parameter "a repeated query parameter (not the first one silently)"
is "$(jbody .error.where)" limit "... where names it"
req POST "/v1/nearest?k=2&k=3" --data-binary "@$(data analytic/icosphere_80faces.off)"
expect_error 400 bad_parameter "nearest with k=2&k=3"
req GET "/v1/health?x=1"
is "$STATUS" 200 "health ignores query parameters (probes add cache-busting ones)"
req GET "/metrics?_=1700000000&_=2"
is "$STATUS" 200 "metrics ignores query parameters"
req GET "/v1/shapes?limit=0"
expect_error 400 bad_parameter "limit 0"
req GET "/v1/shapes?limit=abc"
expect_error 400 bad_parameter "limit not a number"
req GET "/v1/shapes?status=done"
expect_error 400 bad_parameter "unknown status filter"

req POST /v1/distance -H "Content-Type: application/xml" -d '<a/>'
expect_error 415 unsupported_media_type "XML body"
req POST /v1/distance -H "Content-Type: application/merge-patch+json" -d '{"a":"x"'
expect_error 400 bad_json "a +json type is JSON (parsed: 400 for the bad JSON, not 415)"
req POST /v1/distance -H "Content-Type: application/+json" -d '{}'
expect_error 415 unsupported_media_type "application/+json (no subtype) is not a JSON type"
req POST /v1/shapes -F "file=@$(data analytic/icosphere_80faces.off)"
expect_error 415 unsupported_media_type "multipart upload"

req POST /v1/shapes --data-binary ""
expect_error 400 empty_body "empty upload"
req GET /v1/shapes/notanid
expect_error 404 not_found "malformed shape id"
req GET /v1/shapes/0000000000000000000000000000000000000000000000000000000000000000
expect_error 404 not_found "unknown shape id"
req GET /v1/jobs/zz
expect_error 404 not_found "malformed job id"

req GET /metrics
is "$STATUS" 200 "metrics 200"
check "metrics content type is Prometheus text" grep -q "^text/plain; version=0.0.4" <<<"$(header Content-Type)"
check "requests counted by route and status (HEADs with their GET; the absolute-form one too)" grep -q '^specl2d_requests_total{route="/v1/health",method="GET",status="200"} 7$' "$T/body"
check "405s counted as method_not_allowed, not unmatched" grep -q '^specl2d_requests_total{route="method_not_allowed",method="any",status="405"} [1-9]' "$T/body"
check "OPTIONS counted as route options, not unmatched" grep -q '^specl2d_requests_total{route="options",method="OPTIONS",status="204"} [1-9]' "$T/body"
check "no OPTIONS 204 counted as unmatched" bash -c "! grep -q '^specl2d_requests_total{route=\"unmatched\",method=\"any\",status=\"204\"} [1-9]' '$T/body'"
check "404s of unknown paths counted as unmatched" grep -q '^specl2d_requests_total{route="unmatched",method="any",status="404"} [1-9]' "$T/body"
check "latency histogram (all statuses: the 7 above and the 400 without Host)" grep -q '^specl2d_request_duration_seconds_bucket{route="/v1/health",method="GET",le="+Inf"} 8$' "$T/body"
check "queue depth" grep -q '^specl2d_queue_depth 0$' "$T/body"
check "shapes stored" grep -q '^specl2d_shapes{status="ready"} 0$' "$T/body"
check "distance cache counter" grep -q '^specl2d_distance_cache_hits_total 0$' "$T/body"
# every sample line is NAME{labels} VALUE or NAME VALUE
check "exposition format" awk '!/^#/ && !(NF == 2 && $2 ~ /^[0-9.e+-]+$/ && $1 ~ /^[a-z_]+/) {exit 1}' "$T/body"

check "clean stop on SIGTERM" stop_daemon
check "port file removed" test ! -e "$T/port"

# bodies in memory at once are bounded (max_bodies_mb); a flood of idle
# connections is refused past max_connections_per_ip, logged once a second,
# and gone at once when the client closes them
write_conf "max_bodies_mb=2" "max_body_bytes=2000000" "max_connections_per_ip=40"
start_daemon
python3 -c "print('OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n' + '#' * 1500000)" >"$T/big_comment.off"
# another upload holds 1.2 MB of its body in memory (sent, the rest not yet)
python3 - "$PORT" "$T/held1" <<'PY' &
import socket, sys, time
s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=5)
s.sendall(b'POST /v1/shapes HTTP/1.1\r\nHost: x\r\nContent-Length: 1500000\r\n\r\n' + b'#' * 1200000)
time.sleep(0.5)
open(sys.argv[2], 'w').write('held\n')
time.sleep(6)
PY
HOLD1=$!
for _ in $(seq 1 100); do [ -s "$T/held1" ] && break; sleep 0.05; done
req POST /v1/shapes --data-binary "@$T/big_comment.off"
expect_error 503 overloaded "a body that, with another one arriving, is past max_bodies_mb"
check "with Retry-After" test -n "$(header Retry-After)"
req POST /v1/shapes -H "Transfer-Encoding: chunked" --data-binary "@$T/big_comment.off"
expect_error 503 overloaded "the same body chunked (no Content-Length: found while it is read)"
kill "$HOLD1" 2>/dev/null
wait "$HOLD1" 2>/dev/null
for _ in $(seq 1 40); do # the server sees the close a moment later
    req POST /v1/shapes --data-binary "@$T/big_comment.off"
    [ "$STATUS" != 503 ] && break
    sleep 0.05
done
check "once the other body is gone, the same upload is read (not 503: $STATUS)" test "$STATUS" != 503
req POST /v1/shapes --data-binary "@$(data classic/bob_small.off)"
is "$STATUS" 202 "a small body still fits"
# the budget is taken as body bytes arrive, not for a declared length:
# connections that declare 900 kB each (3.6 MB, over max_bodies_mb = 2) and send
# nothing do not make other bodies wait
python3 - "$PORT" "$T/held" <<'PY' &
import socket, sys, time
ss = []
for i in range(4):
    s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=5)
    s.sendall(b'POST /v1/shapes HTTP/1.1\r\nHost: x\r\nContent-Length: 900000\r\n\r\n')
    ss.append(s)
open(sys.argv[2], 'w').write('held\n')
time.sleep(4)
PY
HELD=$!
for i in $(seq 1 100); do [ -s "$T/held" ] && break; sleep 0.05; done
sleep 0.3
req POST /v1/shapes --data-binary "@$(data classic/bunny_small.off)"
is "$STATUS" 202 "4 header-only connections declaring 900 kB: a small upload still fits"
req POST /v1/distance -d '{"b":"00"}'
expect_error 400 missing_field "... and a small JSON body is read and answered"
kill "$HELD" 2>/dev/null
wait "$HELD" 2>/dev/null
python3 - "$PORT" <<'PY' >"$T/flood.out" 2>&1
import socket, sys, time
ss = []
for i in range(120):
    s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=5)
    try:
        s.sendall(b'GET /v1/health HTTP/1.1\r\nHost: x\r\n')
    except OSError:
        pass
    ss.append(s)
time.sleep(1.0)
# a refused connection was closed by the server (EOF or a reset), a held
# one still waits for the rest of its request
refused = 0
for s in ss:
    s.setblocking(False)
    try:
        refused += s.recv(1) == b''
    except BlockingIOError:
        pass
    except OSError:
        refused += 1
for s in ss:
    s.close()
print(refused)
PY
ok $? "120 idle connections opened and closed"
check "past max_connections_per_ip = 40, the other 80 were refused ($(tail -1 "$T/flood.out") closed by the server)" \
    test "$(tail -1 "$T/flood.out")" = 80
req GET /v1/health
is "$STATUS" 200 "the daemon answers at once after the flood"
check "libmicrohttpd's messages are rate-limited (some held back, at most a few lines for 80 refusals)" \
    bash -c "grep -q 'earlier messages of the last second not logged' '$T/stderr' && [ \$(grep -c libmicrohttpd '$T/stderr') -le 4 ]"
check "clean stop" stop_daemon

# a chunked body alone always fits max_bodies_mb (> max_body_bytes): its buffer, which
# doubles as the bytes come, stops at max_body_bytes + 1 (it reached 4 MiB of a 3 MiB budget)
write_conf "max_body_bytes=3000000" "max_bodies_mb=3"
start_daemon
python3 -c "print('OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n' + '#' * 2500000)" >"$T/big25.off"
req POST /v1/shapes -H "Transfer-Encoding: chunked" --data-binary "@$T/big25.off"
check "a 2.5 MB chunked upload alone, max_body_bytes 3000000, max_bodies_mb 3: read, not 503 ($STATUS)" \
    test "$STATUS" != 503 -a "$STATUS" != 413
# a bare query key: 400 where the endpoint takes parameters, ignored by /metrics and /v1/health
req GET "/metrics?1700000000"
is "$STATUS" 200 "/metrics with a bare cache-buster (?1700000000): 200"
req GET "/v1/health?x"
is "$STATUS" 200 "/v1/health?x: 200"
check "stop" stop_daemon

# request_timeout_s starts when the body is in: a mesh body to /v1/nearest
# sent in two parts 2 s apart (under connection_timeout_s, over the 1 s
# deadline) is answered, not 504
write_conf "request_timeout_s=1" "connection_timeout_s=10"
start_daemon
upload "$(data analytic/icosphere_80faces.off)"
A=$(jbody .id)
wait_status "$A" ready 30
ok $? "a shape to search"
python3 - "$PORT" "$(data analytic/icosphere_80faces.off)" >"$T/slow" <<'PY'
import socket, sys, time
body = open(sys.argv[2], 'rb').read()
s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=20)
s.sendall(b'POST /v1/nearest?k=1&n=4 HTTP/1.1\r\nHost: x\r\nConnection: close\r\n'
          b'Content-Length: %d\r\n\r\n' % len(body) + body[:len(body) // 2])
time.sleep(2)
s.sendall(body[len(body) // 2:])
out = b''
while True:
    d = s.recv(65536)
    if not d:
        break
    out += d
print(out.split(b'\r\n')[0].decode('latin-1'))
PY
is "$(cat "$T/slow")" "HTTP/1.1 200 OK" "a body sent in two parts 2 s apart, deadline 1 s: 200"
# bodyless answers given before a body could come (404, 405, OPTIONS) keep
# the connection: a pooled client does not reconnect after each
reuse() { # reuse DESCRIPTION CURL_ARGS...: the second request reuses the connection
    local d=$1
    shift
    curl -sv -m 10 -o /dev/null -o /dev/null "$@" 2>"$T/reuse"
    check "$d" grep -q "Re-using existing connection" "$T/reuse"
    check "$d: no Connection: close" bash -c "! grep -qi '^< connection: close' '$T/reuse'"
}
reuse "404 then health on one connection" "$URL/v1/nope" "$URL/v1/health"
reuse "405 then 405 on one connection" -X PUT "$URL/v1/shapes" "$URL/v1/health"
reuse "OPTIONS then OPTIONS on one connection" -X OPTIONS "$URL/v1/shapes" "$URL/v1/health"
reuse "a %00 path (400) then health on one connection" "$URL/v1/shapes/a%00b" "$URL/v1/health"
check "clean stop" stop_daemon
done_testing
