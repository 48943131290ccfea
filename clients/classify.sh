#!/usr/bin/env bash
# clients/classify.sh: classify a labelled folder of meshes with specl2d.
#
# usage: classify.sh [--server URL] [--token T] [-n 20] [--n0 4] [--out DIR]
#                    [--dims 2] [--poll S] [--offline [--specl2 PATH]] DATA_DIR | LIST.csv
#
#   DATA_DIR/<label>/<mesh files>   every file under a class folder is a shape of that label
#   LIST.csv                        rows `file,label` (paths relative to the CSV's folder;
#                                   a first row `file,label` is a header)
#
# With a daemon (the default, --server http://127.0.0.1:8080): uploads every
# mesh with its label (POST /v1/shapes; a mesh already stored is reused and,
# when stored with another label, relabelled: PATCH /v1/shapes/{id}),
# waits for the eigen-systems, starts one matrix job (POST /v1/jobs) and
# shows its progress, then fetches GET /v1/jobs/{id}/mds and /evaluation.
# --offline computes the same with the local `specl2 matrix`, `mds` and
# `evaluate` instead (no daemon needed).
#
# Writes to --out (default ./classify-out): matrix.csv (name,label,<names>;
# symmetric, zero diagonal), mds.csv (name,label,x1,x2), mds.svg (labelled
# scatter plot, a colour per class), confusion.csv (rows true class, columns
# predicted), evaluation.json; prints accuracy (1-nearest-neighbour
# leave-one-out), nearest-neighbor, first-tier, second-tier and mAP.
# Progress: a status line on a terminal; otherwise (a batch log) a line per 10%
# of the job and at least one a minute (CLASSIFY_PROGRESS_S seconds).
# Needs bash, curl and jq. Exit status: 0 ok, 2 bad input, 1 server or job failure.
set -u
set -o pipefail

SERVER=${SPECL2_SERVER:-http://127.0.0.1:8080}
TOKEN=${SPECL2_TOKEN:-}
N=20
N0=4
OUT=./classify-out
DIMS=2
POLL=1
PROGRESS_S=${CLASSIFY_PROGRESS_S:-60} # not on a terminal: a progress line at least this often
OFFLINE=0
SPECL2=${SPECL2:-specl2}
INPUT=""

die() { echo "classify.sh: $*" >&2; exit "${EXIT:-2}"; }
usage() { sed -n '2,/^[^#]/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; } # the comment block above

while [ $# -gt 0 ]; do
    case $1 in
        --server) [ $# -ge 2 ] || die "--server needs a URL"; SERVER=$2; shift 2 ;;
        --token) [ $# -ge 2 ] || die "--token needs a value"; TOKEN=$2; shift 2 ;;
        -n) [ $# -ge 2 ] || die "-n needs a number"; N=$2; shift 2 ;;
        --n0) [ $# -ge 2 ] || die "--n0 needs a number"; N0=$2; shift 2 ;;
        --out|-o) [ $# -ge 2 ] || die "--out needs a folder"; OUT=$2; shift 2 ;;
        --dims) [ $# -ge 2 ] || die "--dims needs a number"; DIMS=$2; shift 2 ;;
        --poll) [ $# -ge 2 ] || die "--poll needs seconds"; POLL=$2; shift 2 ;;
        --offline) OFFLINE=1; shift ;;
        --specl2) [ $# -ge 2 ] || die "--specl2 needs a path"; SPECL2=$2; shift 2 ;;
        -h|--help) usage; exit 0 ;;
        -*) die "unknown option '$1'; see --help" ;;
        *) [ -z "$INPUT" ] || die "give one DATA_DIR or LIST.csv, not also '$1'"; INPUT=$1; shift ;;
    esac
done
[ -n "$INPUT" ] || { usage >&2; exit 2; }
posint() { # OPTION VALUE: decimal digits, not all zeros
    case $2 in ''|*[!0-9]*) die "$1 must be a positive integer, not '$2'" ;; esac
    case $2 in *[1-9]*) ;; *) die "$1 must be a positive integer, not '$2'" ;; esac
}
posint -n "$N"
posint --n0 "$N0"
posint --dims "$DIMS"
command -v jq >/dev/null || die "jq is needed (apt-get install jq)"
SERVER=${SERVER%/}
TTY=0
[ -t 2 ] && TTY=1

# ---------------------------------------------------------------- the shapes
FILES=()
LABELS=()
is_mesh_name() {
    case ${1,,} in
        *.txt|*.csv|*.md|*.json|*.vts|*.sym|*.spec.txt|*.label|*.annot|*.png|*.svg) return 1 ;;
        .*) return 1 ;;
    esac
    return 0
}
if [ -d "$INPUT" ]; then
    for dir in "$INPUT"/*/; do
        [ -d "$dir" ] || continue
        label=$(basename "$dir")
        for f in "$dir"*; do
            [ -f "$f" ] && is_mesh_name "$(basename "$f")" || continue
            FILES+=("$f")
            LABELS+=("$label")
        done
    done
    [ ${#FILES[@]} -gt 0 ] || die "$INPUT has no <label>/ folders with mesh files (or give a CSV file,label)"
elif [ -f "$INPUT" ]; then
    base=$(dirname "$INPUT")
    line=0
    while IFS= read -r row || [ -n "$row" ]; do
        line=$((line + 1))
        row=${row%$'\r'}
        [ -n "$row" ] || continue
        [ $line -eq 1 ] && [ "$row" = "file,label" ] && continue
        f=${row%%,*}
        l=${row#*,}
        [ "$f" != "$row" ] && [ -n "$f" ] && [ -n "$l" ] || die "$INPUT:$line: expected 'file,label', found '$row'"
        case $l in *,*) die "$INPUT:$line: a label may not contain a comma ('$l')" ;; esac
        case $f in /*) ;; *) f=$base/$f ;; esac
        [ -f "$f" ] || die "$INPUT:$line: no such file '$f'"
        FILES+=("$f")
        LABELS+=("$l")
    done <"$INPUT"
    [ ${#FILES[@]} -gt 0 ] || die "$INPUT lists no shapes"
else
    die "'$INPUT' is neither a folder nor a CSV file"
fi
COUNT=${#FILES[@]}
[ "$COUNT" -ge 2 ] || die "a classification needs at least 2 shapes; found $COUNT"
mkdir -p "$OUT" || die "cannot create the output folder '$OUT'"
T0=$(date +%s)

fmt_s() { # seconds -> "1:23 min" / "12 s"
    local s=${1%.*}
    [ -n "$s" ] || s=0
    if [ "$s" -ge 3600 ]; then printf '%d:%02d h' $((s / 3600)) $((s % 3600 / 60))
    elif [ "$s" -ge 60 ]; then printf '%d:%02d min' $((s / 60)) $((s % 60))
    else printf '%d s' "$s"; fi
}
# the file name without a mesh format's extension (and .gz), as specl2
# names it: a FreeSurfer surface (lh.pial) has none and keeps its name
shape_name() {
    local n ext
    n=$(basename "$1")
    case $n in *.gz | *.GZ) n=${n%.*} ;; esac
    for ext in .off .obj .ply .stl .vtk .surf.gii .gii .sl2 .spec; do
        if [ "${#n}" -gt "${#ext}" ] && [ "$(printf %s "${n: -${#ext}}" | tr '[:upper:]' '[:lower:]')" = "$ext" ]; then
            n=${n:0:$((${#n} - ${#ext}))}
            break
        fi
    done
    printf '%s\n' "$n"
}
say() { [ $TTY = 1 ] && printf '\r\033[K' >&2; echo "$*" >&2; }
status_line() { if [ $TTY = 1 ]; then printf '\r\033[K%s' "$*" >&2; fi; }

# -------------------------------------------------------------- results
print_evaluation() { # evaluation.json -> the summary lines
    jq -r 'def r4: if . == null then "n/a" else . * 10000 | round / 10000 end;
           "accuracy: \(.accuracy | r4)",
           "nearest-neighbor: \(.nearest_neighbor | r4)",
           "first-tier: \(.first_tier | r4)",
           "second-tier: \(.second_tier | r4)",
           "mAP: \(.mean_ap | r4)",
           "(\(.correct) of \(.count) shapes correct; \(.queries) queries over \(.classes|length) classes)"' "$1"
}

# confusion.csv from {classes, confusion}
write_confusion() {
    jq -r '(["true\\predicted"] + .classes | join(",")),
           (range(.classes|length) as $i | [.classes[$i]] + (.confusion[$i] | map(tostring)) | join(","))' \
        "$1" >"$2"
}

# mds.svg from {points: [{name, label, coords}]}: a labelled scatter plot
write_svg() { # mds.json title svg
    jq -r --arg title "$2" '
      def esc: tostring | gsub("&"; "&amp;") | gsub("<"; "&lt;") | gsub(">"; "&gt;") | gsub("\""; "&quot;");
      def fmt: . * 100 | round / 100;
      ["#1f77b4","#ff7f0e","#2ca02c","#d62728","#9467bd","#8c564b","#e377c2","#7f7f7f",
       "#bcbd22","#17becf","#393b79","#637939","#8c6d31","#843c39","#7b4173","#3182bd"] as $pal
      | .points as $p
      | ($p | map(.label) | reduce .[] as $l ([]; if index([$l]) then . else . + [$l] end)) as $cls
      | ($p | map(.coords[0])) as $xs | ($p | map(.coords[1] // 0)) as $ys
      | ($xs | min) as $x0 | ($xs | max) as $x1 | ($ys | min) as $y0 | ($ys | max) as $y1
      | ([($x1 - $x0), ($y1 - $y0)] | max | if . > 0 then . else 1 end) as $span
      | 640 as $W | 640 as $H | 40 as $pad
      | (($W - 2 * $pad) / $span) as $sc
      | "<?xml version=\"1.0\" encoding=\"UTF-8\"?>",
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"820\" height=\"670\" viewBox=\"0 0 820 670\" font-family=\"sans-serif\" font-size=\"12\">",
        "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>",
        "<text x=\"40\" y=\"20\" font-size=\"14\">\($title | esc)</text>",
        "<rect x=\"20\" y=\"30\" width=\"600\" height=\"600\" fill=\"none\" stroke=\"#ccc\"/>",
        ($p[] | . as $q
          | ($cls | index([$q.label])) as $c
          | ($W / 2 + ($q.coords[0] - ($x0 + $x1) / 2) * $sc) as $px
          | (30 + ($H - $pad) / 2 - (($q.coords[1] // 0) - ($y0 + $y1) / 2) * $sc) as $py
          | "<circle cx=\"\($px | fmt)\" cy=\"\($py | fmt)\" r=\"5\" fill=\"\($pal[$c % 16])\" fill-opacity=\"0.85\" stroke=\"black\" stroke-width=\"0.5\"><title>\($q.name | esc) (\($q.label | esc))</title></circle>"),
        ($cls | to_entries[]
          | "<circle cx=\"650\" cy=\"\(50 + 20 * .key)\" r=\"5\" fill=\"\($pal[.key % 16])\" stroke=\"black\" stroke-width=\"0.5\"/><text x=\"662\" y=\"\(54 + 20 * .key)\">\(.value | esc)</text>"),
        "</svg>"' "$1" >"$3"
}

# ================================================================ offline
if [ $OFFLINE = 1 ]; then
    command -v "$SPECL2" >/dev/null || die "--offline needs the specl2 CLI (--specl2 PATH)"
    LIST="$OUT/labels.csv"
    { echo "file,label"; for i in "${!FILES[@]}"; do echo "${FILES[$i]},${LABELS[$i]}"; done; } >"$LIST"
    say "classify.sh: $COUNT shapes, $((COUNT * (COUNT - 1) / 2)) pairs, offline (specl2 matrix -n $N --n0 $N0)"
    EXIT=1
    "$SPECL2" matrix "${FILES[@]}" -n "$N" --n0 "$N0" --labels "$LIST" -o "$OUT/matrix.csv" >/dev/null ||
        die "specl2 matrix failed"
    "$SPECL2" mds "$OUT/matrix.csv" --dims "$DIMS" --json >"$OUT/mds.json" || die "specl2 mds failed"
    "$SPECL2" evaluate "$OUT/matrix.csv" --json >"$OUT/evaluation.json" || die "specl2 evaluate failed"
else
# ================================================================ daemon
    command -v curl >/dev/null || die "curl is needed (apt-get install curl)"
    AUTH=()
    [ -n "$TOKEN" ] && AUTH=(-H "Authorization: Bearer $TOKEN")
    RESP="$OUT/.response"
    # api METHOD PATH [curl args...]: body to $RESP, prints the HTTP status
    api() {
        local m=$1 p=$2
        shift 2
        local code
        code=$(curl -sS -o "$RESP" -w '%{http_code}' -X "$m" "${AUTH[@]+"${AUTH[@]}"}" "$@" "$SERVER$p" 2>"$OUT/.curl_err") ||
            code=000
        echo "${code:-000}"
    }
    api_fail() { # what status: the envelope's code and message; a 4xx (refused) exits 2
        local msg code
        msg=$(jq -r '.error.message // empty' "$RESP" 2>/dev/null)
        code=$(jq -r '.error.code // empty' "$RESP" 2>/dev/null)
        [ "$2" = 000 ] && msg="cannot reach $SERVER: $(head -1 "$OUT/.curl_err") (start specl2d, or use --offline)"
        case $2 in 4??) EXIT=2 ;; *) EXIT=1 ;; esac
        die "$1: HTTP $2${code:+ $code}${msg:+: $msg}"
    }
    code=$(api GET /v1/health)
    [ "$code" = 200 ] || api_fail "health check" "$code"

    # ---- upload
    IDS=()
    NAMES=()
    for i in "${!FILES[@]}"; do
        f=${FILES[$i]}
        name=$(shape_name "$f")
        q="name=$(jq -rn --arg v "$name" '$v|@uri')&label=$(jq -rn --arg v "${LABELS[$i]}" '$v|@uri')"
        status_line "classify.sh: uploading $((i + 1))/$COUNT $f"
        code=$(api POST "/v1/shapes?$q" --data-binary "@$f" -H 'Content-Type: application/octet-stream')
        case $code in
            200|201|202) ;;
            *) api_fail "upload of $f" "$code" ;;
        esac
        id=$(jq -r '.id' "$RESP")
        stored_label=$(jq -r '.label // empty' "$RESP")
        if [ "$code" = 200 ] && [ "$stored_label" != "${LABELS[$i]}" ]; then
            # this run's labels are the folders' (or the CSV's): the daemon's
            # evaluation reads the stored ones, so store them
            body=$(jq -cn --arg l "${LABELS[$i]}" '{label: $l}')
            pcode=$(api PATCH "/v1/shapes/$id" -d "$body" -H 'Content-Type: application/json')
            [ "$pcode" = 200 ] || api_fail "relabelling shape $id ($f)" "$pcode"
            say "classify.sh: $f was already stored as shape $id with label '$stored_label'; relabelled '${LABELS[$i]}'"
        fi
        for k in "${!IDS[@]}"; do
            [ "${IDS[$k]}" = "$id" ] && EXIT=2 die "$f is the same mesh as ${FILES[$k]} (shape $id); list each shape once"
        done
        IDS+=("$id")
        NAMES+=("$name")
    done
    say "classify.sh: uploaded $COUNT shapes in $(fmt_s $(( $(date +%s) - T0 )))"

    # ---- wait for the eigen-systems
    T1=$(date +%s)
    pending=("${IDS[@]}")
    while [ ${#pending[@]} -gt 0 ]; do
        still=()
        for id in "${pending[@]}"; do
            code=$(api GET "/v1/shapes/$id")
            [ "$code" = 200 ] || api_fail "status of shape $id" "$code"
            st=$(jq -r '.status' "$RESP")
            case $st in
                ready) ;;
                failed) EXIT=1 die "shape $id ($(jq -r '.name' "$RESP")) failed: $(jq -r '.error.message // .error // "no eigen-system"' "$RESP")" ;;
                *) still+=("$id") ;;
            esac
        done
        pending=("${still[@]+"${still[@]}"}")
        if [ ${#pending[@]} -gt 0 ]; then
            status_line "classify.sh: eigen-systems $((COUNT - ${#pending[@]}))/$COUNT ready, $(fmt_s $(( $(date +%s) - T1 ))) so far"
            sleep "$POLL"
        fi
    done
    say "classify.sh: all $COUNT eigen-systems ready ($(fmt_s $(( $(date +%s) - T1 ))))"

    # ---- the matrix job
    body=$(printf '%s\n' "${IDS[@]}" | jq -R . | jq -sc --argjson n "$N" --argjson n0 "$N0" \
        '{type: "matrix", shapes: ., n: $n, n0: $n0}')
    code=$(api POST /v1/jobs -H 'Content-Type: application/json' --data-binary "$body")
    [ "$code" = 202 ] || [ "$code" = 200 ] || api_fail "starting the matrix job" "$code"
    JOB=$(jq -r '.id' "$RESP")
    TOTAL=$(jq -r '.progress.total' "$RESP")
    say "classify.sh: job $JOB: $TOTAL pairs (n = $N, n0 = $N0)"
    cancel_job() {
        say "classify.sh: interrupted; cancelling job $JOB"
        curl -sS -o /dev/null -X DELETE "${AUTH[@]+"${AUTH[@]}"}" "$SERVER/v1/jobs/$JOB" 2>/dev/null
        exit 130
    }
    trap cancel_job INT TERM
    T2=$(date +%s)
    last_line=$T2
    while :; do
        code=$(api GET "/v1/jobs/$JOB")
        [ "$code" = 200 ] || api_fail "status of job $JOB" "$code"
        st=$(jq -r '.status' "$RESP")
        read -r done total left < <(jq -r '"\(.progress.done) \(.progress.total) \(.progress.remaining_s // "null")"' "$RESP")
        case $st in
            done) break ;;
            failed|canceled) trap - INT TERM
                EXIT=1 die "job $JOB $st: $(jq -r '.error.message // "no message"' "$RESP")" ;;
        esac
        if [ "$left" = null ]; then lefts="?"; else lefts=$(fmt_s "$left"); fi
        pct=0
        [ "$total" -gt 0 ] && pct=$((100 * done / total))
        line="classify.sh: job $JOB $st: $done/$total pairs ($pct%), $(fmt_s $(( $(date +%s) - T2 ))) elapsed, $lefts left"
        if [ $TTY = 1 ]; then status_line "$line"; else
            # not a terminal (a batch log): a line per 10% step, and at least one
            # a minute (PROGRESS_S) while a step takes longer
            step=$((pct / 10))
            now=$(date +%s)
            if [ "${last_step:-x}" != "$step" ] || [ $((now - last_line)) -ge "$PROGRESS_S" ]; then
                echo "$line" >&2
                last_step=$step
                last_line=$now
            fi
        fi
        sleep "$POLL"
    done
    trap - INT TERM
    JOB_S=$(( $(date +%s) - T2 ))
    say "classify.sh: job $JOB done: $TOTAL pairs in $(fmt_s $JOB_S) ($(fmt_s "$(jq -r '.progress.elapsed_s' "$RESP")") server time)"
    cp "$RESP" "$OUT/job.json"

    # matrix.csv: rows in our order (the job's ids are ours)
    jq -r --argjson names "$(printf '%s\n' "${NAMES[@]}" | jq -R . | jq -s .)" \
          --argjson labels "$(printf '%s\n' "${LABELS[@]}" | jq -R . | jq -s .)" '
        def q: tostring | if test("[,\"\r\n]") then "\"" + gsub("\""; "\"\"") + "\"" else . end;
        (["name", "label"] + $names | map(q) | join(",")),
        (range(.ids | length) as $i | [$names[$i], $labels[$i]] + .matrix[$i]
           | map(if type == "number" then tostring else q end) | join(","))' \
        "$OUT/job.json" >"$OUT/matrix.csv" || EXIT=1 die "the job's result has no matrix"

    code=$(api GET "/v1/jobs/$JOB/mds?dims=$DIMS")
    [ "$code" = 200 ] || api_fail "MDS of job $JOB" "$code"
    # the script's names and labels (the daemon may hold older ones for a re-uploaded mesh)
    jq --argjson names "$(printf '%s\n' "${NAMES[@]}" | jq -R . | jq -s .)" \
       --argjson labels "$(printf '%s\n' "${LABELS[@]}" | jq -R . | jq -s .)" \
       '.points |= [to_entries[] | .value + {name: $names[.key], label: $labels[.key]}]' \
       "$RESP" >"$OUT/mds.json"
    code=$(api GET "/v1/jobs/$JOB/evaluation")
    [ "$code" = 200 ] || api_fail "evaluation of job $JOB" "$code"
    cp "$RESP" "$OUT/evaluation.json"
    rm -f "$RESP" "$OUT/.curl_err"
fi

# ---------------------------------------------------------------- files
jq -r '(["name", "label"] + ([range(.dims)] | map("x\(. + 1)")) | join(",")),
       (.points[] | [.name, .label] + (.coords | map(tostring)) | join(","))' \
    "$OUT/mds.json" >"$OUT/mds.csv"
write_svg "$OUT/mds.json" "classical MDS of d_$N (n0 = $N0), $COUNT shapes" "$OUT/mds.svg"
write_confusion "$OUT/evaluation.json" "$OUT/confusion.csv"
say "classify.sh: wrote $OUT/matrix.csv, mds.csv, mds.svg, confusion.csv, evaluation.json ($(fmt_s $(( $(date +%s) - T0 ))) in all)"
print_evaluation "$OUT/evaluation.json"
