# bench/lib.sh: shared pieces of the benchmark scripts (sourced, not run).
#
#   bench_help "$0" "$@"   -h/--help: print the script's header comment, exit 0
#   bench_need FILE        FILE must be an executable of the build dir, else exit 2
#                          saying how to build it
#   bench_wait_port PID PORTFILE ERRFILE
#                          wait (10 s) for a started specl2d's port file; if it
#                          does not come or the daemon exits, print its stderr, exit 1

bench_help() {
    local self=$1
    shift
    case "${1:-}" in
    -h | --help)
        # the comment block after the shebang, without the leading '# '
        sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$self"
        exit 0
        ;;
    esac
}

bench_need() {
    if [ ! -x "$1" ]; then
        echo "$(basename "$0"): $1 not found; build it first, e.g. meson setup build-rel -Dbuildtype=release && ninja -C build-rel (and pass that build directory)" >&2
        exit 2
    fi
}

bench_wait_port() {
    local pid=$1 port=$2 err=$3 i
    for i in $(seq 1 100); do
        [ -s "$port" ] && return 0
        if ! kill -0 "$pid" 2>/dev/null; then break; fi
        sleep 0.1
    done
    echo "$(basename "$0"): specl2d did not start:" >&2
    sed 's/^/  /' "$err" >&2
    exit 1
}
