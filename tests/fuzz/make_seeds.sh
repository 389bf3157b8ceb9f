#!/usr/bin/env bash
# Regenerates the binary seeds of fuzz_submission (corpus/submission/*.bin) from the readable
# SubmitJobRequest text protos in seeds/. Needs protoc.
set -euo pipefail
cd "$(dirname "$0")"
for f in seeds/*.txtpb; do
  protoc --proto_path=../../proto --encode=dem.v1.SubmitJobRequest dem/v1/dem.proto < "$f" \
    > "corpus/submission/$(basename "$f" .txtpb).bin"
done
