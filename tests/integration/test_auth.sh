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
upload "$(data classic/bob_small.off)" "" -H "Authorization: Bearer $W"
is "$STATUS" 202 "write token uploads"
B=$(jbody .id)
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
req GET /v1/shapes -H "Authorization: Bearer $W"
is "$STATUS" 200 "auth_reads: write token reads too"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$A\",\"n\":4}"
expect_error 401 unauthorized "auth_reads: distance needs a token"
req GET /metrics
expect_error 401 unauthorized "auth_reads: metrics need a token"
req GET /v1/health
is "$STATUS" 200 "health is always open"
done_testing
