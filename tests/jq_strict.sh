# tests/jq_strict.sh, sourced by the shell suites (tests/cli/*.sh, tests/integration/lib.sh).
# jq 1.6 -e exits 0 on empty input, so a check on an answer that never came
# (an empty body, a command that printed nothing) passed: `jq -e` here reads
# its input with `input`, which fails (exit 5) when there is none
jq() {
    if [ "${1:-}" != -e ]; then
        command jq "$@"
        return
    fi
    shift
    local opts=()
    while [ $# -gt 0 ]; do
        case $1 in
        --arg | --argjson | --slurpfile | --rawfile) opts+=("$1" "$2" "$3"); shift 3 ;;
        -*) opts+=("$1"); shift ;;
        *) break ;;
        esac
    done
    local f=$1 o
    shift
    for o in "${opts[@]}"; do
        if [ "$o" = -n ]; then # no input by design: as it is
            command jq -e "${opts[@]}" "$f" "$@"
            return
        fi
    done
    command jq -e -n "${opts[@]}" "input | ($f)" "$@"
}
export -f jq
