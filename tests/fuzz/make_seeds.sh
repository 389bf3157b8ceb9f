#!/usr/bin/env bash
# Regenerates the binary seeds (corpus/TARGET/*.bin) from the readable text protos in seeds/:
# fuzz_submission's SubmitJobRequests (seeds/*.txtpb), fuzz_worker_upload's CompleteRequest and
# ReportRequest (seeds/worker_upload/), fuzz_experiment's ImportExperimentRequest (seeds/experiment/).
# Needs protoc.
set -euo pipefail
cd "$(dirname "$0")"
for f in seeds/*.txtpb; do
  protoc --proto_path=../../proto --encode=dem.v1.SubmitJobRequest dem/v1/dem.proto < "$f" \
    > "corpus/submission/$(basename "$f" .txtpb).bin"
done
encode() {  # MESSAGE TXTPB TARGET
  protoc --proto_path=../../proto --encode="dem.v1.$1" dem/v1/dem.proto < "$2" > "corpus/$3/$(basename "$2" .txtpb).bin"
}
encode CompleteRequest seeds/worker_upload/complete_triaxial.txtpb worker_upload
encode ReportRequest seeds/worker_upload/report.txtpb worker_upload
encode ImportExperimentRequest seeds/experiment/import.txtpb experiment
