"""The client: dem.v1.JobService with demctl's units and defaults.

Units are demctl's (``demctl submit triaxial --help``): rd and strains in %, stresses in kPa, E_c in
MPa, angles in degrees. The defaults are not written here: the client asks the server for them once
(GetDefaults, core's defaults, the same values demctl's flags default to) and overrides what the
caller passes. What comes back (jobs, samples, experiments, campaigns) is the wire's messages, in SI
(proto/dem/v1/dem.proto); results() is samples.csv as a DataFrame.
"""
import datetime
import itertools
import json
import os
import time
from collections import namedtuple

import grpc

from . import errors
from ._stubs import pb, pb_grpc

# samples.csv's columns (demctl run triaxial, demctl results --format csv; core's sample_columns())
# and the Sample field each comes from.
SAMPLE_COLUMNS = ["step", "time", "eps1", "eps3", "epsv", "sigma1", "sigma3", "q", "p", "porosity", "z",
                  "rotation", "unbalanced", "rotation_path"]
_SAMPLE_FIELDS = ["step", "time_s", "eps1", "eps3", "eps_v", "sigma1_pa", "sigma3_pa", "q_pa", "p_pa", "porosity",
                  "coordination", "rotation_rad", "unbalanced", "rotation_path_rad"]

_KINDS = {
    "porosity-bounds": pb.JOB_KIND_POROSITY_BOUNDS,
    "sample": pb.JOB_KIND_SAMPLE,
    "triaxial": pb.JOB_KIND_TRIAXIAL,
}
_TERMINAL = (pb.JOB_STATE_SUCCEEDED, pb.JOB_STATE_FAILED, pb.JOB_STATE_CANCELLED)

# keyword: (demctl flag, wire field, scale from the keyword's unit to SI, unit, kinds that have it).
# P: porosity bounds, S: sample, T: triaxial. Special keywords (model, rd, n_min/n_max, cycles,
# snapshots, packing, strain_rate, rd_at) are converted in _job_spec; their rows name the field they set.
_PST, _ST, _T = "PST", "ST", "T"
JOB_KEYWORDS = {
    "model": ("--model", "sample.spheres_per_element", None, "1R | 2R | 3R | 4R", _PST),
    "ang": ("--ang", "sample.angularity", 1.0, "-", _PST),
    "ec": ("--ec", "material.contact_modulus_pa", 1e6, "MPa", _PST),
    "alpha": ("--alpha", "material.stiffness_ratio", 1.0, "-", _PST),
    "phi": ("--phi", "material.friction_deg", 1.0, "deg", _PST),
    "density": ("--density", "material.density_kg_per_m3", 1.0, "kg/m^3", _PST),
    "damping": ("--damping", "material.local_damping", 1.0, "-", _PST),
    "elements": ("--elements", "sample.elements", None, "count", _PST),
    "rmax_rmin": ("--rmax-rmin", "sample.rmax_over_rmin", 1.0, "-", _PST),
    "sigma0": ("--sigma0", "refd.sigma0_pa", 1e3, "kPa", _PST),
    "growth_rate": ("--growth-rate", "refd.growth_rate", 1.0, "per step", _PST),
    "growth_inertial_number": ("--growth-inertial-number", "refd.growth_inertial_number", 1.0, "-", _PST),
    "preparation_damping": ("--preparation-damping", "refd.damping", 1.0, "-", _PST),
    "frictionless_damping": ("--frictionless-damping", "refd.frictionless_damping", 1.0, "-", _PST),
    "fire_time_step": ("--fire-time-step", "refd.fire_time_step_factor", 1.0, "-", _PST),
    "max_stiffness_ratio": ("--max-stiffness-ratio", "refd.max_stiffness_ratio", 1.0, "-", _PST),
    "seed": ("--seed", "sample.seed", None, "integer", _PST),
    "rd": ("--rd", "rd", 1e-2, "%", _ST),
    "rd_at": ("--rd-at", "rd_at", None, "prepared | sigma3", _ST),
    "sigma3": ("--sigma3", "sigma3_pa", 1e3, "kPa", _ST),
    "n_min": ("--n-min", "bounds.n_min", 1.0, "-", _ST),
    "n_max": ("--n-max", "bounds.n_max", 1.0, "-", _ST),
    "final_strain": ("--final-strain", "triaxial.final_strain", 1e-2, "%", _T),
    "inertial_number": ("--inertial-number", "triaxial.inertial_number", 1.0, "-", _T),
    "strain_rate": ("--strain-rate", "triaxial.strain_rate_per_s", 1.0, "1/s", _T),
    "sample_interval": ("--sample-interval", "triaxial.sample_interval", 1e-2, "%", _T),
    "initial_sample_interval": ("--initial-sample-interval", "triaxial.initial_sample_interval", 1e-2, "%", _T),
    "cycles": ("--cycles", "triaxial.cycles", 1e-2, "% (AT), fraction of q", _T),
    "snapshots": ("--snapshots", "triaxial.snapshot_strains", 1e-2, "%", _T),
    "packing": ("--packing", "packing", None, "file", _T),
}
# The campaign's own keywords (demctl calibrate): keyword -> (flag, field, scale, unit).
CAMPAIGN_KEYWORDS = {
    "budget": ("--budget", "settings.budget", None, "jobs"),
    "candidates": ("--candidates", "settings.candidates_per_round", None, "per round"),
    "replicates": ("--replicates", "settings.replicates", None, "per candidate"),
    "passes": ("--passes", "settings.max_passes", None, "per model"),
    "tol_phi_c": ("--tol-phi-c", "settings.tolerance_phi_c_deg", 1.0, "deg"),
    "tol_nu0": ("--tol-nu0", "settings.tolerance_nu0", 1.0, "-"),
    "tol_e0": ("--tol-e0", "settings.tolerance_e0", 1e-2, "%"),
    "tol_phi_peak": ("--tol-phi-peak", "settings.tolerance_phi_peak_deg", 1.0, "deg"),
    "tol_psi": ("--tol-psi", "settings.tolerance_psi_deg", 1.0, "deg"),
    "ang_range": ("--ang-range", "settings.angularity", 1.0, "(min, max)"),
    "alpha_range": ("--alpha-range", "settings.stiffness_ratio", 1.0, "(min, max)"),
    "ec_range": ("--ec-range", "settings.contact_modulus_pa", 1e6, "(min, max) MPa"),
    "phi_range": ("--phi-range", "settings.friction_deg", 1.0, "(min, max) deg"),
    "no_model_switch": ("--no-model-switch", "settings.no_model_switch", None, "bool"),
    "no_early_stop": ("--no-early-stop", "settings.early_stop", None, "bool"),
}
# demctl calibrate has no such flags: the campaign sets them.
_NOT_FOR_CAMPAIGNS = ("rd", "rd_at", "sigma3", "n_min", "n_max", "packing")
# rd_at: where rd is meant (demctl --rd-at), the wire's RdAt.
_RD_AT = {"prepared": pb.RD_AT_PREPARATION, "sigma3": pb.RD_AT_SIGMA3}
# Keywords whose list is one job's (a sweep uses it for every job).
_LIST_VALUED = ("cycles", "snapshots")
# core's field of the crossing rule (dem::JobSpec::kCrossingField): --ang's.
_CROSSING_FIELD = "sample.angularity, sample.rmax_over_rmin"

Sweep = namedtuple("Sweep", "name job_ids")
Sweep.__doc__ = "A submitted sweep: its name and the ids of its jobs, in submission order."


def keyword_of(field):
    """The keyword of this client that sets a wire field ("triaxial.cycles[1].at_strain" -> "cycles")."""
    if field == _CROSSING_FIELD:
        return "ang"
    for table in (JOB_KEYWORDS, CAMPAIGN_KEYWORDS):
        for keyword, row in table.items():
            name = row[1]
            if field == name or (field.startswith(name) and field[len(name)] in "[. "):
                return keyword
    if field.startswith("campaign.base."):
        return keyword_of(field[len("campaign.base."):])
    return None


def _id(job):
    """A job (or campaign) id from an int or a message with an id."""
    return int(job.id) if hasattr(job, "id") else int(job)


def _is_list(v):
    return isinstance(v, (list, tuple, range)) or (hasattr(v, "__array__") and getattr(v, "ndim", 0) == 1)


def _set(msg, path, value):
    *parents, last = path.split(".")
    for p in parents:
        msg = getattr(msg, p)
    setattr(msg, last, value)


def _refuse(keyword, value, allowed, field=None):
    row = JOB_KEYWORDS.get(keyword) or CAMPAIGN_KEYWORDS.get(keyword)
    field = field or (row[1] if row else keyword)
    return errors.InvalidArgument("%s = %r: allowed %s" % (keyword, value, allowed), field, repr(value), allowed,
                                  keyword, code=None)


def _number(keyword, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise _refuse(keyword, value, "a number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise _refuse(keyword, value, "a number") from None


def _integer(keyword, value):
    if isinstance(value, bool):
        raise _refuse(keyword, value, "an integer")
    try:
        if int(value) != value:
            raise ValueError
        return int(value)
    except (TypeError, ValueError, OverflowError):
        raise _refuse(keyword, value, "an integer") from None


def _model(keyword, value, allowed=("1R", "2R", "3R", "4R")):
    text = str(value).strip().upper()
    if text not in allowed:
        raise _refuse(keyword, value, ", ".join(allowed))
    return int(text[0])


def _cycles(value):
    """cycles as [(AT_percent, FRACTION), ...] or [AT_percent, ...] (FRACTION 0.5) or demctl's "AT[:F],..."."""
    if isinstance(value, str):
        items = [] if not value.strip() else value.split(",")
        value = [tuple(i.split(":")) if ":" in i else i for i in items]
    out = []
    for item in value:
        at, fraction = (item if _is_list(item) else (item, 0.5))
        out.append(pb.LoadCycle(at_strain=1e-2 * _number("cycles", float(at)),
                                unload_to_fraction=_number("cycles", float(fraction))))
    return out


class Watch:
    """The samples of a job as they come (WatchJob), an iterator.

    Yields dem.v1.Sample messages in seq order (and dem.v1.Progress messages with progress=True); stops
    when the job has ended (``job`` then holds it: state, error, macro). A broken stream (the server
    restarted, the network dropped) is resumed with ``after_seq`` = the last seq received, so no
    sample is missed or repeated; it gives up (Unavailable) after ``reconnect_timeout`` seconds of
    failed attempts. ``close()`` ends it.
    """

    def __init__(self, client, job, after_seq=0, progress=False, reconnect_timeout=60.0):
        self._client = client
        self.job_id = _id(job)
        self.last_seq = int(after_seq)
        self.progress = progress
        self.reconnect_timeout = reconnect_timeout
        self.reconnects = 0  # streams resumed after a break
        self.job = None  # the last dem.v1.Job the server sent
        self._call = None
        self._iter = self._events()

    def __iter__(self):
        return self

    def __next__(self):
        return next(self._iter)

    def close(self):
        if self._call is not None:
            self._call.cancel()
        self._iter.close()

    def _events(self):
        failing_since = None
        delay = 0.1
        while True:
            request = pb.WatchJobRequest(id=self.job_id, after_seq=self.last_seq)
            call = self._client._stub.WatchJob(request, metadata=self._client._metadata)
            self._call = call
            try:
                for event in call:
                    failing_since, delay = None, 0.1
                    kind = event.WhichOneof("event")
                    if kind == "sample":
                        if event.sample.seq <= self.last_seq:
                            continue
                        self.last_seq = event.sample.seq
                        yield event.sample
                    elif kind == "job":
                        self.job = event.job
                    elif kind == "progress" and self.progress:
                        yield event.progress
                if self.job is not None and self.job.state in _TERMINAL:
                    return
            except grpc.RpcError as e:
                if e.code() != grpc.StatusCode.UNAVAILABLE:
                    raise errors.from_rpc_error(e) from None
                now = time.monotonic()
                failing_since = failing_since or now
                if now - failing_since > self.reconnect_timeout:
                    raise errors.Unavailable("job %d: no stream for %.0f s: %s" % (
                        self.job_id, self.reconnect_timeout, e.details()), e.code()) from None
            finally:
                call.cancel()
                self._call = None
            self.reconnects += 1
            time.sleep(delay)
            delay = min(2 * delay, 1.0)


class Client:
    """A connection to dem-server's JobService.

    address: HOST:PORT (default $DEMCTL_SERVER, else 127.0.0.1:50051, as demctl)
    token:   a bearer token (default $DEMCTL_TOKEN); token_file: a file holding one (demctl --token-file)
    root_certificates: PEM of the CA (bytes, or a file path) for a server with TLS (demctl --tls-ca)
    timeout: seconds per unary call
    """

    def __init__(self, address=None, token=None, token_file=None, root_certificates=None, timeout=30.0):
        self.address = address or os.environ.get("DEMCTL_SERVER") or "127.0.0.1:50051"
        if token is None and token_file is not None:
            with open(token_file) as f:
                token = f.read().strip()
        if token is None:
            token = os.environ.get("DEMCTL_TOKEN") or None
        self._metadata = (("authorization", "Bearer " + token),) if token else ()
        self.timeout = timeout
        # As demctl: a watcher waits at most 1 s between attempts to reach a restarted server.
        options = [("grpc.initial_reconnect_backoff_ms", 100), ("grpc.max_reconnect_backoff_ms", 1000),
                   ("grpc.max_receive_message_length", 256 << 20)]
        if root_certificates is not None:
            if isinstance(root_certificates, str):
                with open(root_certificates, "rb") as f:
                    root_certificates = f.read()
            creds = grpc.ssl_channel_credentials(root_certificates=root_certificates)
            self._channel = grpc.secure_channel(self.address, creds, options=options)
        else:
            self._channel = grpc.insecure_channel(self.address, options=options)
        self._stub = pb_grpc.JobServiceStub(self._channel)
        self._defaults = {}

    def close(self):
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _call(self, method, request, keyword_of_field=keyword_of):
        try:
            return getattr(self._stub, method)(request, timeout=self.timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise errors.from_rpc_error(e, keyword_of_field) from None

    # ---- defaults and specs -------------------------------------------------------------------------

    def defaults(self, kind="triaxial"):
        """The server's dem.v1.Defaults for a job kind ("porosity-bounds", "sample", "triaxial"): core's
        defaults, those of demctl's flags. Asked once per kind."""
        if kind not in _KINDS:
            raise _refuse("kind", kind, ", ".join(_KINDS), field="kind")
        if kind not in self._defaults:
            self._defaults[kind] = self._call("GetDefaults", pb.GetDefaultsRequest(kind=_KINDS[kind]))
        return self._defaults[kind]

    def job_spec(self, kind="triaxial", **keywords):
        """The dem.v1.JobSpec that submit(kind, **keywords) sends: the server's defaults, overridden by
        the keywords in demctl's units (see submit_triaxial). Checks only what demctl checks before core
        (syntax, required and exclusive keywords); the ranges are the server's (core's)."""
        spec = pb.JobSpec()
        spec.CopyFrom(self.defaults(kind).job)
        return _job_spec(spec, kind, keywords)

    # ---- jobs ---------------------------------------------------------------------------------------

    def submit(self, kind="triaxial", sweep=None, **keywords):
        """Submits a job (demctl submit KIND); returns its id. Keywords as submit_triaxial."""
        request = pb.SubmitJobRequest(spec=self.job_spec(kind, **keywords), sweep=sweep or "")
        return self._call("SubmitJob", request).job.id

    def submit_triaxial(self, rd, sigma3, sweep=None, **keywords):
        """Submits a drained triaxial test (demctl submit triaxial); returns the job id.

        Each keyword is the demctl flag of the same name ('_' for '-'), in its unit; a keyword left out
        takes the server's default (GetDefaults: core's, as demctl's flags):
          rd [%] (--rd, required), sigma3 [kPa] (--sigma3, required),
          rd_at "prepared" | "sigma3" (--rd-at: rd of the sample as prepared at sigma0, the default, or
          after the isotropic compression to sigma3; the job's rd_prepared and rd_at_sigma3 have both),
          model "1R".."4R" (--model), ang (--ang), ec [MPa] (--ec), alpha (--alpha), phi [deg] (--phi),
          density [kg/m^3] (--density), damping (--damping), elements (--elements),
          rmax_rmin (--rmax-rmin), seed (--seed),
          sigma0 [kPa] (--sigma0), growth_rate, growth_inertial_number, preparation_damping,
          frictionless_damping, fire_time_step, max_stiffness_ratio (the REFD flags),
          n_min, n_max (--n-min, --n-max: both or neither; skip the porosity-bounds job),
          final_strain [%] (--final-strain), inertial_number (--inertial-number) or strain_rate [1/s]
          (--strain-rate, not both), sample_interval [%], initial_sample_interval [%],
          cycles: [(AT [%], FRACTION), ...] or [AT, ...] (FRACTION 0.5) or "AT[:F],..." (--cycles),
          snapshots: [eps1 [%], ...] (--snapshots), packing: a file path (--packing; no rd then).
        sweep: add the job to this sweep (--sweep NAME).
        A refused value raises InvalidArgument with field, value, allowed and keyword.
        """
        return self.submit("triaxial", sweep=sweep, rd=rd, sigma3=sigma3, **keywords)

    def submit_sample(self, rd, sigma3, sweep=None, **keywords):
        """A sample at RD compressed to sigma3 (demctl submit sample); keywords as submit_triaxial."""
        return self.submit("sample", sweep=sweep, rd=rd, sigma3=sigma3, **keywords)

    def submit_porosity_bounds(self, sweep=None, **keywords):
        """The porosity bounds of a material (demctl submit porosity-bounds); keywords as submit_triaxial."""
        return self.submit("porosity-bounds", sweep=sweep, **keywords)

    def sweep(self, kind="triaxial", name=None, **keywords):
        """Submits every combination of the keywords' lists as one sweep (demctl sweep KIND); returns a
        Sweep (name, job_ids). Any keyword may be a list (rd=[47, 73], sigma3=[100, 200, 300]); the
        last list keyword varies fastest. cycles, snapshots and packing are one job's, used by every
        job. Every combination is checked by the server (validate_only) before any job is submitted.
        name: default sweep-<UTC time>, as demctl."""
        name = name or datetime.datetime.now(datetime.timezone.utc).strftime("sweep-%Y%m%d-%H%M%S")
        lists = [(k, list(v)) for k, v in keywords.items() if k not in _LIST_VALUED and _is_list(v)]
        for k, values in lists:
            if not values:
                raise _refuse(k, values, "a non-empty list")
        combos = []
        for values in itertools.product(*[v for _, v in lists]):
            one = dict(keywords)
            one.update(zip([k for k, _ in lists], values))
            combos.append(self.job_spec(kind, **one))
        for spec in combos:
            self._call("SubmitJob", pb.SubmitJobRequest(spec=spec, sweep=name, validate_only=True))
        ids = [self._call("SubmitJob", pb.SubmitJobRequest(spec=spec, sweep=name)).job.id for spec in combos]
        return Sweep(name, ids)

    def job(self, job):
        """The dem.v1.Job (demctl show ID)."""
        return self._call("GetJob", pb.GetJobRequest(id=_id(job)))

    def jobs(self, state=None, kind=None, sweep=None):
        """Every job (demctl jobs), optionally of a state ("queued", pb.JOB_STATE_RUNNING, ...), kind or sweep."""
        request = pb.ListJobsRequest(sweep=sweep or "", page_size=1000)
        if state is not None:
            request.state = state if isinstance(state, int) else pb.JobState.Value("JOB_STATE_" + state.upper())
        if kind is not None:
            request.kind = kind if isinstance(kind, int) else _KINDS[kind]
        out = []
        while True:
            page = self._call("ListJobs", request)
            out.extend(page.jobs)
            if not page.next_page_token:
                return out
            request.page_token = page.next_page_token

    def sweeps(self):
        """Every sweep (demctl sweep list): dem.v1.Sweep messages."""
        return list(self._call("ListSweeps", pb.ListSweepsRequest()).sweeps)

    def cancel(self, job):
        """Cancels a job (demctl cancel ID); returns the dem.v1.Job."""
        return self._call("CancelJob", pb.CancelJobRequest(id=_id(job)))

    def watch(self, job, after_seq=0, progress=False, reconnect_timeout=60.0):
        """The job's samples as they come, from seq after_seq + 1: a Watch (an iterator of dem.v1.Sample)
        that resumes a broken stream where it broke and ends when the job ends (demctl watch ID)."""
        return Watch(self, job, after_seq=after_seq, progress=progress, reconnect_timeout=reconnect_timeout)

    def wait(self, job, timeout=None, poll=0.5):
        """Polls the job until it has ended; returns it. Raises TimeoutError after `timeout` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            j = self.job(job)
            if j.state in _TERMINAL:
                return j
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError("job %d is still %s after %s s" % (j.id, pb.JobState.Name(j.state), timeout))
            time.sleep(poll)

    def _succeeded_results(self, job):
        r = self._call("GetResults", pb.GetResultsRequest(id=_id(job)))
        if r.job.state != pb.JOB_STATE_SUCCEEDED:
            state = pb.JobState.Name(r.job.state)[len("JOB_STATE_"):].lower()
            why = " (%s)" % r.job.error if r.job.error else ""
            raise errors.JobNotSucceeded("job %d is %s%s: results exist once it has succeeded" % (
                r.job.id, state, why), r.job)
        return r

    def results(self, job):
        """The samples of a succeeded triaxial job as a pandas DataFrame with samples.csv's columns
        (demctl results ID --format csv): step, time [s], eps1, eps3, epsv, sigma1, sigma3, q, p [Pa],
        porosity, z (coordination), rotation [rad], unbalanced, rotation_path [rad]. attrs: job_id, result (result.json)."""
        import pandas as pd

        r = self._succeeded_results(job)
        if r.job.spec.kind != pb.JOB_KIND_TRIAXIAL:
            raise errors.DemError("job %d is not a triaxial job: it has no samples (see result())" % r.job.id)
        data = {col: [getattr(s, f) for s in r.samples] for col, f in zip(SAMPLE_COLUMNS, _SAMPLE_FIELDS)}
        df = pd.DataFrame(data, columns=SAMPLE_COLUMNS)
        df["step"] = df["step"].astype("int64")
        df.attrs["job_id"] = r.job.id
        df.attrs["result"] = json.loads(r.result_json) if r.result_json else {}
        return df

    def result(self, job):
        """result.json of a succeeded job, as a dict (demctl results ID --format json)."""
        return json.loads(self._succeeded_results(job).result_json)

    # ---- experiments and campaigns ------------------------------------------------------------------

    def import_experiment(self, name, sigma3, rd, eps1, q, eps_v, strain_units="percent", stress_units="kPa",
                          epsv_positive="dilation", source=""):
        """Imports a laboratory drained triaxial test (demctl experiment import): sigma3 [kPa], rd [%], and
        the curve as three sequences, eps1 and eps_v in strain_units ("percent" or "fraction"), q in
        stress_units ("Pa", "kPa", "MPa"), eps_v positive in "dilation" or "contraction". Returns the
        dem.v1.Experiment (its macro parameters computed by the server)."""
        strain = {"percent": 1e-2, "%": 1e-2, "fraction": 1.0, "-": 1.0}.get(strain_units)
        if strain is None:
            raise _refuse("strain_units", strain_units, "percent, fraction", field="strain_units")
        stress = {"pa": 1.0, "kpa": 1e3, "mpa": 1e6}.get(str(stress_units).lower())
        if stress is None:
            raise _refuse("stress_units", stress_units, "Pa, kPa, MPa", field="stress_units")
        if epsv_positive not in ("dilation", "contraction"):
            raise _refuse("epsv_positive", epsv_positive, "dilation, contraction", field="epsv_positive")
        sign = 1.0 if epsv_positive == "dilation" else -1.0
        eps1, q, eps_v = list(eps1), list(q), list(eps_v)
        if not (len(eps1) == len(q) == len(eps_v)):
            raise _refuse("eps_v", "%d, %d, %d values" % (len(eps1), len(q), len(eps_v)),
                          "eps1, q and eps_v of the same length", field="experiment.points")
        e = pb.Experiment(name=name, sigma3_pa=1e3 * _number("sigma3", sigma3), rd=1e-2 * _number("rd", rd),
                          source=source)
        for a, b, c in zip(eps1, q, eps_v):
            e.points.add(eps1=strain * float(a), q_pa=stress * float(b), eps_v=sign * strain * float(c))
        return self._call("ImportExperiment", pb.ImportExperimentRequest(experiment=e), _experiment_keyword)

    def experiment(self, name):
        """One experiment with its curve (demctl experiment show NAME)."""
        return self._call("GetExperiment", pb.GetExperimentRequest(name=name))

    def experiments(self):
        """Every experiment, without curves (demctl experiment list)."""
        return list(self._call("ListExperiments", pb.ListExperimentsRequest()).experiments)

    def campaign_spec(self, experiment, **keywords):
        """The dem.v1.CampaignSpec calibrate(experiment, **keywords) sends; `experiment` a name or a list
        of names (several experiments: the first is spec.experiment, the others more_experiments)."""
        spec = pb.CampaignSpec()
        spec.CopyFrom(self.defaults("triaxial").campaign)
        names = [experiment] if isinstance(experiment, str) else list(experiment) if _is_list(experiment) else []
        if not names or not all(isinstance(n, str) for n in names):
            # The count and repeated names are the server's to refuse (complete_campaign_spec).
            raise _refuse("experiment", experiment, "an experiment's name or a list of experiments' names",
                          field="campaign.experiment")
        spec.experiment = names[0]
        spec.more_experiments.extend(names[1:])
        job = {k: v for k, v in keywords.items() if k not in CAMPAIGN_KEYWORDS}
        for k in _NOT_FOR_CAMPAIGNS:
            if k in job:
                raise TypeError("calibrate() got the keyword %r: the campaign sets it (demctl calibrate has no --%s)"
                                % (k, k.replace("_", "-")))
        _job_spec(spec.base, "triaxial", job, campaign_base=True)
        s = spec.settings
        for k, v in keywords.items():
            if k not in CAMPAIGN_KEYWORDS:
                continue
            _, field, scale, _ = CAMPAIGN_KEYWORDS[k]
            name = field[len("settings."):]
            if k == "no_model_switch":
                s.no_model_switch = bool(v)
            elif k == "no_early_stop":
                # Unset: the server stops step (d) candidates early (its default for new campaigns).
                s.early_stop = not bool(v)
            elif scale is None:
                n = _integer(k, v)
                if n <= 0:  # 0 on the wire means "the default": a 0 given is refused, as demctl does
                    raise _refuse(k, v, "an integer >= 1")
                setattr(s, name, n)
            elif k.endswith("_range"):
                if not _is_list(v) or len(v) != 2:
                    raise _refuse(k, v, "(MIN, MAX)")
                r = getattr(s, name)
                r.min, r.max = scale * _number(k, v[0]), scale * _number(k, v[1])
            else:
                x = _number(k, v)
                if not x > 0:  # as above
                    raise _refuse(k, v, "> 0")
                setattr(s, name, scale * x)
        return spec

    def calibrate(self, experiment, **keywords):
        """Starts a calibration campaign against an imported experiment (demctl calibrate --experiment
        NAME), or several at once given a list of names (--experiment A,B: every candidate runs at each,
        each step's target met at all of them; at most 8, each once); returns the campaign id. Keywords: those of submit_triaxial but rd, sigma3, n_min, n_max,
        packing (the campaign's starting values default to the server's: 2R, ang 1, alpha 0.1, E_c 800
        MPa, phi 25 deg; final_strain defaults to the experiment's last eps1), and budget, candidates,
        replicates (samples per candidate, seeds seed..seed+R-1, each a job of the budget; 2 or more give each
        step a 95 % interval), passes (of the four steps per model, 1..10, default 4: while phi_c is off its
        tolerance after step (d), all four again from the best values; 1: one pass),
        tol_phi_c [deg], tol_nu0, tol_e0 [%], tol_phi_peak [deg], tol_psi [deg] (the closing check after step
        (d): outside it the campaign switches 2R -> 3R -> 4R and calibrates all four again), ang_range, alpha_range, ec_range [MPa],
        phi_range [deg] as (MIN, MAX), no_model_switch, no_early_stop (the flags of demctl calibrate)."""
        spec = self.campaign_spec(experiment, **keywords)
        return self._call("StartCampaign", pb.StartCampaignRequest(spec=spec), _campaign_keyword).id

    def campaign(self, campaign):
        """The dem.v1.Campaign with its candidates (demctl campaign show ID)."""
        return self._call("GetCampaign", pb.GetCampaignRequest(id=_id(campaign)))

    def campaigns(self):
        """Every campaign, without candidates (demctl campaign list)."""
        return list(self._call("ListCampaigns", pb.ListCampaignsRequest()).campaigns)

    def cancel_campaign(self, campaign):
        """Cancels a campaign and its unfinished jobs (demctl campaign cancel ID)."""
        return self._call("CancelCampaign", pb.CancelCampaignRequest(id=_id(campaign)))


def _experiment_keyword(field):
    return {"experiment.sigma3_pa": "sigma3", "experiment.rd": "rd", "experiment.name": "name"}.get(field)


def _campaign_keyword(field):
    if field.startswith("campaign: "):
        field = field[len("campaign: "):]
    if field.startswith("campaign.more_experiments") or field == "campaign.experiment":
        return "experiment"  # calibrate()'s first argument
    return keyword_of(field)


def _job_spec(spec, kind, keywords, campaign_base=False):
    """Sets `keywords` (demctl's units) on `spec` (the defaults of `kind`)."""
    letter = {"porosity-bounds": "P", "sample": "S", "triaxial": "T"}[kind]
    for k in keywords:
        if k not in JOB_KEYWORDS or letter not in JOB_KEYWORDS[k][4]:
            raise TypeError("%s job: unknown keyword %r (allowed: %s)" % (
                kind, k, ", ".join(x for x, row in JOB_KEYWORDS.items() if letter in row[4])))
    kw = dict(keywords)
    packing = kw.pop("packing", None)
    if packing is not None:
        if "rd" in kw:
            raise _refuse("rd", kw["rd"], "no rd with packing (the packing is sheared as it is)")
        with open(packing) as f:
            spec.packing = f.read()
        spec.packing_name = str(packing)
        kw["rd"] = 0
    if letter in "ST" and not campaign_base:
        for k, allowed in (("rd", "0..100 (%)"), ("sigma3", ">= sigma0 (kPa)")):
            if k not in kw:
                raise errors.InvalidArgument("%s is missing: allowed %s, required by a %s job" % (k, allowed, kind),
                                             JOB_KEYWORDS[k][1], None, allowed, k)
    if ("n_min" in kw) != ("n_max" in kw):
        given = "n_min" if "n_min" in kw else "n_max"
        other = "n_max" if given == "n_min" else "n_min"
        raise _refuse(given, kw[given], "only together with %s (both or neither)" % other)
    if "strain_rate" in kw and "inertial_number" in kw:
        raise _refuse("strain_rate", kw["strain_rate"], "either strain_rate or inertial_number")
    for k, v in kw.items():
        flag, field, scale, _, _ = JOB_KEYWORDS[k]
        if k == "model":
            # A campaign starts from 2R or 3R (step (a) switches 2R -> 3R), as demctl calibrate.
            allowed = ("2R", "3R") if campaign_base else ("1R", "2R", "3R", "4R")
            spec.sample.spheres_per_element = _model(k, v, allowed)
        elif k in ("elements", "seed"):
            _set(spec, field, _integer(k, v))
        elif k == "rd_at":
            if str(v).strip() not in _RD_AT:
                raise _refuse(k, v, ", ".join(_RD_AT))
            spec.rd_at = _RD_AT[str(v).strip()]
        elif k == "cycles":
            del spec.triaxial.cycles[:]
            spec.triaxial.cycles.extend(_cycles(v))
        elif k == "snapshots":
            values = [v] if not _is_list(v) and not isinstance(v, str) else (
                [x for x in v.split(",")] if isinstance(v, str) else v)
            del spec.triaxial.snapshot_strains[:]
            spec.triaxial.snapshot_strains.extend(scale * _number(k, float(x)) for x in values)
        elif k == "strain_rate":
            rate = _number(k, v)
            if not rate > 0:  # 0 would mean "from the inertial number": a rate given is a rate
                raise _refuse(k, v, "> 0 (1/s)")
            spec.triaxial.strain_rate_per_s = rate
        else:
            _set(spec, field, scale * _number(k, v))
    if "n_min" in kw:
        spec.bounds_given = True
    return spec
