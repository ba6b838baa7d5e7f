#!/usr/bin/env sh
# Builds the Fast DDS DDS Security peer (fastdds_secure.cpp) into OUT (default
# ./fastdds_secure), installing Debian's Fast DDS 2.9 (libfastrtps-dev, with its builtin
# security plugins) and g++ with apt-get when they are missing. Called by
# bridge/tests/dds_security.rs before it enters its network namespace (apt needs the network).
set -eu

here=$(cd "$(dirname "$0")" && pwd)
out="${1:-fastdds_secure}"

if [ ! -e /usr/include/fastdds/dds/domain/DomainParticipant.hpp ] || ! command -v g++ >/dev/null 2>&1; then
    echo "fastdds_secure: installing libfastrtps-dev and g++ (apt-get)" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq libfastrtps-dev g++ >/dev/null
fi

# Rebuilt only when the source is newer than the binary.
if [ ! -x "$out" ] || [ "$here/fastdds_secure.cpp" -nt "$out" ]; then
    g++ -std=c++17 -O1 -Wall -Wextra "$here/fastdds_secure.cpp" -o "$out.tmp" -lfastrtps -lfastcdr
    mv "$out.tmp" "$out"
fi
