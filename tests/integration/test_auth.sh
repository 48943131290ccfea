#!/usr/bin/env bash
# Tokens: open until one exists; then uploads, deletes and jobs need a
# write (or admin) token, reads stay open; auth_reads = yes closes reads
# too; health is always open. 401 without/with a wrong token, 403 with too
# small a scope. Tokens are never stored in clear.
. "$(dirname "$0")/lib.sh"
write_conf
start_daemon
ICO=$(data analytic/icosphere_80faces.off)

upload "$ICO"
is "$STATUS" 202 "no token yet: uploads are open"
A=$(jbody .id)

W=$("$SPECL2D" token create --db "$T/db" --scope write)
ok $? "token create --scope write"
R=$("$SPECL2D" token create --db "$T/db" --scope read)
AD=$("$SPECL2D" token create --db "$T/db" --scope admin)
check "token looks like sl2_<id>_<secret>" grep -Eq '^sl2_[0-9a-f]{16}_[0-9a-f]{64}$' <<<"$W"
"$SPECL2D" token create --db "$T/db" --scope read --scope admin >/dev/null 2>"$T/err"
is "$?" 2 "token create with --scope twice: exit 2"
is "$(cat "$T/err")" "specl2d: token create: --scope is given twice; give it once" "... saying so"
"$SPECL2D" token list --db >/dev/null 2>"$T/err"
is "$?" 2 "token list --db without a value: exit 2"
is "$(cat "$T/err")" "specl2d: token list: --db needs a value" "... saying so"
"$SPECL2D" token create --db "$T/db" --scope root >/dev/null 2>&1
is "$?" 2 "unknown scope: usage error"
check "the secret is not in the database file" bash -c "! grep -q '${W:21}' '$T/db' '$T/db-wal' 2>/dev/null"

upload "$(data classic/bob_small.off)"
expect_error 401 unauthorized "upload without a token once one exists"
check "401 has WWW-Authenticate: Bearer" grep -q "^Bearer" <<<"$(header WWW-Authenticate)"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer sl2_0000000000000000_$(printf '%064d' 0)"
expect_error 401 unauthorized "wrong token"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer ${W%?}x"
expect_error 401 unauthorized "token with one changed character"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Basic Zm9vOmJhcg=="
expect_error 401 unauthorized "not a bearer token"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer $R"
expect_error 403 forbidden "read token cannot upload"
# a bodyless 401/403 keeps the connection (the second request reuses it)
Z0=$(printf '%064d' 0)
Z1=$(printf '%064d' 1)
curl -sv -m 10 -o /dev/null -o /dev/null -X DELETE "$URL/v1/shapes/$Z0" "$URL/v1/shapes/$Z1" 2>"$T/reuse"
check "DELETE without a token: 401 twice on one connection" \
    bash -c "[ \$(grep -c '^< HTTP/1.1 401' '$T/reuse') = 2 ] && grep -q 'Re-using existing connection' '$T/reuse'"
curl -sv -m 10 -o /dev/null -o /dev/null -X DELETE -H "Authorization: Bearer $R" "$URL/v1/shapes/$Z0" \
    "$URL/v1/shapes/$Z1" 2>"$T/reuse"
check "DELETE with a read token: 403 twice on one connection" \
    bash -c "[ \$(grep -c '^< HTTP/1.1 403' '$T/reuse') = 2 ] && grep -q 'Re-using existing connection' '$T/reuse'"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer $W"
is "$STATUS" 202 "write token uploads"
B=$(jbody .id)
# the token is checked when the headers arrive, before any body byte: no
# "100 Continue" and nothing uploaded, so a client without a token does not
# send its whole body to hear 401
head -c 3000000 /dev/zero >"$T/zeros"
UP=$(curl -s -m 20 -o "$T/body" -D "$T/hdrs" -H 'Expect: 100-continue' -w '%{http_code} %{size_upload}' \
    --data-binary "@$T/zeros" "$URL/v1/shapes")
STATUS=${UP% *}
expect_error 401 unauthorized "Expect: 100-continue without a token"
is "${UP#* }" 0 "... and curl uploaded no body byte"
check "... and heard no 100 Continue" bash -c "! grep -qi '^HTTP/1.1 100' '$T/hdrs'"
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer $R"
expect_error 403 forbidden "403 before the body too"
# a declared 256 MB body that never comes: the 401 comes at once
python3 - "$PORT" >"$T/raw" <<'PY2'
import socket, sys
s = socket.create_connection(('127.0.0.1', int(sys.argv[1])), timeout=5)
s.sendall(b'POST /v1/shapes HTTP/1.1\r\nHost: x\r\nContent-Length: 268435455\r\n\r\n')
print(s.recv(4096).decode('latin-1').split('\r\n')[0])
PY2
is "$(cat "$T/raw")" "HTTP/1.1 401 Unauthorized" "a declared body that is not sent: 401 when the headers are in"
req DELETE "/v1/shapes/$B"
expect_error 401 unauthorized "delete without a token"
req DELETE "/v1/shapes/$B" -H "Authorization: Bearer $R"
expect_error 403 forbidden "delete with a read token"
req DELETE "/v1/shapes/$B" -H "Authorization: Bearer $AD"
is "$STATUS" 200 "admin token deletes"
req POST /v1/jobs -d "{\"type\":\"matrix\",\"shapes\":[\"$A\",\"$A\"]}"
expect_error 401 unauthorized "jobs need a token"
req POST /v1/jobs -H "Authorization: Bearer $W" -d "{\"type\":\"matrix\",\"shapes\":[\"$A\",\"$A\"]}"
expect_error 400 bad_parameter "with a token the request itself is checked"

req GET /v1/shapes
is "$STATUS" 200 "reads stay open"
req GET "/v1/shapes/$A"
is "$STATUS" 200 "get stays open"
req GET /metrics
is "$STATUS" 200 "metrics open"

stop_daemon
write_conf "auth_reads=yes"
start_daemon
req GET /v1/shapes
expect_error 401 unauthorized "auth_reads: list needs a token"
req GET /v1/shapes -H "Authorization: Bearer $R"
is "$STATUS" 200 "auth_reads: read token reads"
is "$(curl -s -m 10 -I -o /dev/null -w '%{http_code}' "$URL/v1/shapes")" 401 "auth_reads: HEAD needs a token as GET does"
is "$(curl -s -m 10 -I -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $R" "$URL/v1/shapes")" 200 \
    "auth_reads: HEAD with a read token"
is "$(curl -s -m 10 -X OPTIONS -o /dev/null -w '%{http_code}' "$URL/v1/shapes")" 204 "auth_reads: OPTIONS is open"
req GET /v1/shapes -H "Authorization: Bearer $W"
is "$STATUS" 200 "auth_reads: write token reads too"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$A\",\"n\":4}"
expect_error 401 unauthorized "auth_reads: distance needs a token"
req GET /metrics
expect_error 401 unauthorized "auth_reads: metrics need a token"
req GET /v1/health
is "$STATUS" 200 "health is always open"

# list and revoke, on the running daemon
"$SPECL2D" token list --db "$T/db" >"$T/tokens" 2>/dev/null
ok $? "token list"
is "$(wc -l <"$T/tokens")" 3 "three tokens listed"
check "a line is ID, scope, ISO time; the ID is the token's" \
    grep -Eq "^${W:4:16}"$'\t'"write"$'\t'"[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9:]{8}Z$" "$T/tokens"
check "the listing holds no secret" bash -c "! grep -q '${W:21}' '$T/tokens'"
"$SPECL2D" token revoke --db "$T/db" "${R:4:16}"
ok $? "revoke the read token by its id"
req GET /v1/shapes -H "Authorization: Bearer $R"
expect_error 401 unauthorized "a revoked token stops working at once"
req GET /v1/shapes -H "Authorization: Bearer $W"
is "$STATUS" 200 "the others still work"
"$SPECL2D" token revoke --db "$T/db" "${R:4:16}" 2>"$T/err"
is "$?" 2 "revoking it again: exit 2"
check "and the message says there is no such token" grep -q "no token with id ${R:4:16}" "$T/err"
"$SPECL2D" token revoke --db "$T/db" nonsense 2>/dev/null
is "$?" 2 "revoke with neither an id nor a token: exit 2"
"$SPECL2D" token revoke --db "$T/db" "$W" && "$SPECL2D" token revoke --db "$T/db" "$AD" 2>"$T/err"
ok $? "revoke the others by their token text"
check "revoking the last says the daemon is open again" grep -q "open to every client again" "$T/err"
req GET /v1/shapes
is "$STATUS" 200 "no tokens left: open again (auth_reads or not)"
"$SPECL2D" token list --db "$T/nonexistent.db" 2>/dev/null
is "$?" 2 "token list of a missing database: exit 2 (not created)"
check "... and not created" test ! -e "$T/nonexistent.db"
"$SPECL2D" token --help >"$T/help" 2>"$T/err"
is "$?" 0 "token --help: exit 0"
check "... the help on stdout names every subcommand and the scopes" \
    bash -c "grep -q '^  create ' '$T/help' && grep -q '^  list ' '$T/help' && grep -q '^  revoke ' '$T/help' && grep -q 'admin > write > read' '$T/help' && test ! -s '$T/err'"
"$SPECL2D" token create --db "$T/help.db" --scope write -h >/dev/null 2>&1
is "$?" 0 "token create ... -h: the same help, exit 0"
check "... and no database made for it" test ! -e "$T/help.db"
(cd "$T" && "$SPECL2D" token list --db -h >/dev/null 2>"$T/err")
is "$?" 2 "token list --db -h: -h is the database's name, not a help request"
check "... which does not exist" grep -q -- "-h: no such database" "$T/err"
check "the help names PATCH among the requests a write token allows" grep -q '(PATCH)' "$T/help"
done_testing
