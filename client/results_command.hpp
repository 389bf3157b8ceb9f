#pragma once
// `demctl results ID --format csv|json [--out FILE]`: csv = the samples as dem::samples_csv (the
// same bytes as `demctl run triaxial` writes in samples.csv); json = the result.json the worker made.
// Written atomically to FILE, else to stdout. A job that has not succeeded: exit 1, naming its state.
#include "service_client.hpp"
#include "service_options.hpp"

namespace demctl {

int results_command(ServiceClient& client, const ResultsOptions& o);

}  // namespace demctl
