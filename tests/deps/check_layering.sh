#!/usr/bin/env bash
# Checks that the libraries' dependencies run one way (docs/architecture.md, "Layout"):
#   common/base <- common/game <- common/job;  common/base <- common/net
#   worker/train (the trainer) <- the rest of worker/
#   server/ and client/ use common/ and the protocol, never worker/ (nor each other)
# from the project's #include lines, and, given a build directory, that the coordinator
# and the CLI link neither the trainer nor the worker's libraries.
# Usage: check_layering.sh SOURCE_DIR [BUILD_DIR]. Exits 1 naming every include or link
# that breaks a rule.
set -u
src=$1
build=${2:-}
cd "$src" || exit 2
status=0

# allowed DIR PATTERN: the project includes a file under DIR may have (an extended regex
# over the included path; system and library headers are not the project's).
check() {
  local dir=$1 allowed=$2
  local hits
  hits=$(git ls-files "$dir" | grep -E '\.(cc|h)$' | xargs -r grep -nE '^#include "' |
    sed -E 's/^([^:]+:[0-9]+):#include "([^"]+)".*/\1 \2/' |
    while read -r where path; do
      case $path in
        common/* | server/* | client/* | worker/* | tells/*)
          [[ $path =~ $allowed ]] || echo "$where includes $path" ;;
      esac
    done)
  if [[ -n $hits ]]; then
    echo "$dir may include only files matching $allowed:"
    echo "$hits" | sed 's/^/  /'
    status=1
  fi
}

check common/base '^common/base/'
check common/game '^common/(base|game)/'
check common/job '^(common/(base|game|job)/|tells/v1/)'
check common/net '^common/(base|net)/'
check worker/train '^(common/(base|game)/|worker/train/)'
check server '^(common/|server/|tells/v1/)'
check client '^(common/|client/|tells/v1/)'

eigen=$(git ls-files common server client | grep -E '\.(cc|h)$' | xargs -r grep -lE '^#include [<"]Eigen' )
if [[ -n $eigen ]]; then
  echo "only the trainer uses Eigen; these include it: $eigen"
  status=1
fi

if [[ -n $build ]]; then
  for program in server/CMakeFiles/tells-coordinator.dir client/CMakeFiles/tells.dir; do
    link=$build/$program/link.txt
    if [[ ! -f $link ]]; then
      echo "no $link: build first"
      status=1
    elif grep -qE 'libtells_(train|job_run|daemon)\.a|worker/' "$link"; then
      echo "$program links the worker's libraries: $(grep -oE '[^ ]*(libtells_(train|job_run|daemon)\.a|worker/)[^ ]*' "$link" | tr '\n' ' ')"
      status=1
    fi
  done
fi
[[ $status == 0 ]] && echo "layering: every include and link runs one way"
exit $status
