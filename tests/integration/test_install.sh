#!/usr/bin/env bash
# `meson install` into a scratch DESTDIR: every path the installed systemd
# unit names exists there (the daemon, its configuration, the README it
# documents), the configuration loads and the daemon answers, the CLI runs,
# and the unit is valid for systemd when systemd-analyze can check it.
# usage: test_install.sh BUILD_DIR
set -u
B=$1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
failed=0
ok() { n=$((n+1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; failed=$((failed+1)); fi; }

meson install -C "$B" --destdir "$T" --no-rebuild --quiet >"$T/log" 2>&1
ok $? "meson install --destdir (log: $(tail -1 "$T/log"))"
unit=$(find "$T" -name specl2d.service -path '*/systemd/system/*' | head -1)
ok $([ -n "$unit" ] && echo 0 || echo 1) "the unit is installed under lib/systemd/system (${unit#"$T"})"
exe=$(sed -n 's/^ExecStart=\([^ ]*\) .*/\1/p' "$unit")
conf=$(sed -n 's/^ExecStart=.* --config \([^ ]*\).*/\1/p' "$unit")
doc=$(sed -n 's|^Documentation=file://||p' "$unit")
ok $([ -x "$T$exe" ] && echo 0 || echo 1) "ExecStart's daemon is installed there: $exe"
ok $([ -f "$T$conf" ] && echo 0 || echo 1) "its --config file is installed there: $conf"
ok $([ -f "$T$doc" ] && echo 0 || echo 1) "its Documentation= file is installed there: $doc"
ok $(grep -q '@[a-z]*@' "$unit" && echo 1 || echo 0) "no placeholder left in the unit"
ok $(grep -q '^RestartPreventExitStatus=2$' "$unit" && echo 0 || echo 1) "a configuration error is not retried forever"
# the installed configuration is the daemon's defaults and loads
"$T$exe" --config "$T$conf" --db "$T/x.db" --listen 127.0.0.1:0 --port-file "$T/port" >/dev/null 2>"$T/err" &
pid=$!
for _ in $(seq 1 100); do [ -s "$T/port" ] && break; sleep 0.05; done
ok $([ -s "$T/port" ] && echo 0 || echo 1) "the installed daemon starts with the installed configuration ($(head -1 "$T/err"))"
health=$(curl -s -m 10 "http://127.0.0.1:$(cat "$T/port" 2>/dev/null)/v1/health" | jq -r .status 2>/dev/null)
ok $([ "$health" = ok ] && echo 0 || echo 1) "... and answers GET /v1/health ($health)"
kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null
# the CLI is installed beside the daemon and runs from there
mesh=${SL2_TEST_DATA:-$(dirname "$0")/../data}/valid/icosphere_320.off
cli=$(dirname "$T$exe")/specl2
out=$("$cli" info "$mesh" --json 2>&1 | jq -r .vertices 2>/dev/null)
ok $([ -x "$cli" ] && [ "$out" = 162 ] && echo 0 || echo 1) "the installed specl2 runs: info of a mesh (${cli#"$T"}: $out vertices)"
if command -v systemd-analyze >/dev/null && systemd-analyze --version >/dev/null 2>&1; then
    # verify resolves ExecStart= on the real root: point it at the installed binary
    sed "s|^ExecStart=$exe |ExecStart=$T$exe |" "$unit" >"$T/specl2d.service"
    systemd-analyze verify "$T/specl2d.service" >"$T/verify" 2>&1
    rc=$?
    # a missing User= on this machine is not the unit's fault (it also makes
    # verify's status non-zero); anything else it says is
    [ -z "$(grep -v -e "specl2d.*user" -e "Failed to resolve user" "$T/verify")" ] && rc=0 || rc=1
    ok $rc "systemd-analyze verify: no errors in the unit ($(head -2 "$T/verify" | tr '\n' ' '))"
fi
# the library: headers, libspecl2.a and specl2.pc are installed, and a
# program that uses only the public headers builds from pkg-config alone
pc=$(find "$T" -name specl2.pc | head -1)
ok $([ -n "$pc" ] && [ -f "$(dirname "$pc")/../libspecl2.a" ] && echo 0 || echo 1) "libspecl2.a and specl2.pc are installed (${pc#"$T"})"
inc=$(find "$T" -path '*/include/sl2/sl2.h' | head -1)
ok $([ -n "$inc" ] && [ ! -e "$(dirname "$inc")/alloc_test.h" ] && echo 0 || echo 1) "the public headers are installed, the tests' alloc_test.h is not"
cat >"$T/prog.c" <<'C'
#include <stdio.h>
#include <sl2/sl2.h>
int main(int argc, char **argv) {
    (void)argc;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_operator *op = NULL;
    sl2_eigen *e = NULL;
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = 4;
    if (sl2_mesh_read(argv[1], NULL, &m, &err) != SL2_OK || sl2_operator_build(m, NULL, &op, &err) != SL2_OK ||
        sl2_eigen_solve(op, &eo, &e, &err) != SL2_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 2;
    }
    printf("%zu %.6f\n", sl2_mesh_vertex_count(m), sl2_eigen_values(e)[1]);
    sl2_eigen_destroy(e);
    sl2_operator_destroy(op);
    sl2_mesh_destroy(m);
    return 0;
}
C
flags=$(PKG_CONFIG_SYSROOT_DIR="$T" PKG_CONFIG_PATH="$(dirname "$pc")" pkg-config --cflags --libs specl2 2>"$T/pc.err")
# a sanitizer build's library needs the program built with the same sanitizers
san=$(jq -r '.[] | select(.name == "b_sanitize") | .value' "$B/meson-info/intro-buildoptions.json" 2>/dev/null)
[ -n "$san" ] && [ "$san" != none ] && flags="-fsanitize=$san $flags"
cc -std=c11 -Wall -Wextra -pedantic -Werror -o "$T/prog" "$T/prog.c" $flags >"$T/cc.err" 2>&1
ok $? "a program on the installed headers and library builds with pkg-config's flags ($(head -1 "$T/cc.err"))"
out=$("$T/prog" "${SL2_TEST_DATA:-$(dirname "$0")/../data}/valid/icosphere_320.off" 2>&1)
ok $([ "${out%% *}" = 162 ] && echo 0 || echo 1) "and runs: reads a mesh and solves its eigen-system ($out)"
echo "1..$n"
[ "$failed" -eq 0 ]
