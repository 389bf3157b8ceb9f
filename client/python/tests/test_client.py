"""The Python client against a real dem-server and dem-worker (conftest.py)."""
import io
import signal

import pandas as pd
import pytest

from conftest import LONG, SMALL, SMALL_FLAGS, poll_until
from demservice import (SAMPLE_COLUMNS, Client, InvalidArgument, JobNotSucceeded, NotFound, pb)


def _comparable(spec):
    """A stored spec without what the server sets (the preparation job it shares)."""
    s = pb.JobSpec()
    s.CopyFrom(spec)
    s.prepared_sample_job = 0
    s.ClearField("bounds")
    return s


def test_defaults_are_cores_and_units_are_demctls(service, client):
    d = client.defaults("triaxial")
    assert d.job.kind == pb.JOB_KIND_TRIAXIAL
    # core's defaults (dem/material.hpp, sample_preparation.hpp, triaxial_shear.hpp), as demctl's flags
    assert d.job.sample.elements == 8000
    assert d.job.sample.spheres_per_element == 3
    assert d.job.material.contact_modulus_pa == 800e6
    assert d.job.triaxial.final_strain == 0.20
    assert d.job.rd == 0 and d.job.sigma3_pa == 0
    spec = client.job_spec(rd=73, sigma3=200, ec=50, final_strain=10, cycles=[(1, 0.5)], snapshots=[0, 5])
    assert spec.rd == 0.73 and spec.sigma3_pa == 200e3
    assert spec.material.contact_modulus_pa == 50e6
    assert spec.triaxial.final_strain == pytest.approx(0.10)
    assert spec.triaxial.cycles[0].at_strain == 0.01
    assert list(spec.triaxial.snapshot_strains) == [0.0, 0.05]
    assert spec.material.friction_deg == d.job.material.friction_deg  # not given: the default

    # The same job through demctl and through the client: the same spec on the server.
    r = service.demctl("submit", "triaxial", *SMALL_FLAGS, "--rd", "50", "--sigma3", "20")
    assert r.returncode == 0, r.stderr
    by_demctl = int(r.stdout.split()[-1])
    by_python = client.submit_triaxial(rd=50, sigma3=20, **SMALL)
    assert _comparable(client.job(by_demctl).spec) == _comparable(client.job(by_python).spec)
    assert client.wait(by_python, timeout=120).state == pb.JOB_STATE_SUCCEEDED


def test_submit_watch_and_results_as_samples_csv(service, client):
    job = client.submit_triaxial(rd=50, sigma3=25, **SMALL)
    w = client.watch(job)
    seqs = [s.seq for s in w]
    assert w.job is not None and w.job.state == pb.JOB_STATE_SUCCEEDED, w.job
    assert seqs == list(range(1, len(seqs) + 1)) and len(seqs) > 5

    # Resuming after a given seq: exactly the samples after it.
    k = len(seqs) // 2
    assert [s.seq for s in client.watch(job, after_seq=k)] == seqs[k:]
    # Breaking the stream midway (closing it) and going on from the last seq received.
    first = client.watch(job)
    got = [next(first).seq for _ in range(3)]
    first.close()
    got += [s.seq for s in client.watch(job, after_seq=got[-1])]
    assert got == seqs

    df = client.results(job)
    assert list(df.columns) == SAMPLE_COLUMNS
    assert len(df) == len(seqs)
    assert df.attrs["job_id"] == job and isinstance(df.attrs["result"], dict) and df.attrs["result"]
    r = service.demctl("results", str(job), "--format", "csv")
    assert r.returncode == 0, r.stderr
    csv = pd.read_csv(io.StringIO(r.stdout), float_precision="round_trip")
    pd.testing.assert_frame_equal(df, csv, check_exact=True)
    assert client.result(job) == df.attrs["result"]


def test_rd_at_sigma3_gives_both_rds(service, client):
    """Issue 20: rd_at="sigma3" (demctl --rd-at sigma3) targets the RD after the isotropic compression;
    the job and result.json carry both RDs and the preparations tried."""
    assert client.job_spec(rd=50, sigma3=20, **SMALL).rd_at == pb.RD_AT_PREPARATION  # the default
    spec = client.job_spec(rd=50, sigma3=20, rd_at="sigma3", **SMALL)
    assert spec.rd_at == pb.RD_AT_SIGMA3
    r = service.demctl("submit", "triaxial", *SMALL_FLAGS, "--rd", "50", "--sigma3", "20", "--rd-at", "sigma3")
    assert r.returncode == 0, r.stderr
    job = client.submit_triaxial(rd=50, sigma3=20, rd_at="sigma3", **SMALL)
    assert _comparable(client.job(int(r.stdout.split()[-1])).spec) == _comparable(client.job(job).spec)
    done = client.wait(job, timeout=300)
    assert done.state == pb.JOB_STATE_SUCCEEDED, done.error
    assert done.spec.prepared_sample_job == 0
    assert len(done.rd_attempts) >= 1 and done.rd_attempts[0].target_rd == 0.5
    assert done.rd_at_sigma3 == done.rd_reached == done.rd_attempts[-1].rd_at_sigma3
    assert done.rd_prepared == done.rd_attempts[-1].rd_prepared > 0
    result = client.result(job)
    assert result["rd_at"] == "sigma3" and result["inputs"]["rd_at"] == "sigma3"
    assert result["rd_at_sigma3_percent"] == pytest.approx(100 * done.rd_at_sigma3, rel=1e-12)
    assert result["rd_prepared_percent"] == pytest.approx(100 * done.rd_prepared, rel=1e-12)
    assert len(result["rd_attempts"]) == len(done.rd_attempts)
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=20, rd_at="sigma0")
    assert (e.value.keyword, e.value.field) == ("rd_at", "rd_at")
    assert e.value.allowed == "prepared, sigma3"
    with pytest.raises(TypeError):
        client.calibrate("t", rd_at="sigma3")


def test_watch_resumes_after_a_server_restart_without_gaps(own_service):
    s = own_service
    port = 0
    address = s.start_server(port)
    port = int(address.rsplit(":", 1)[1])
    s.start_worker()
    with Client(address) as c:
        job = c.submit_triaxial(**LONG)
        w = c.watch(job, reconnect_timeout=60)
        seqs = []
        restarted = False
        for sample in w:
            seqs.append(sample.seq)
            if not restarted and len(seqs) >= 10:
                # The server goes away mid-stream and comes back on the same port and database.
                s.stop_server(signal.SIGTERM)
                s.start_server(port)
                restarted = True
        assert restarted, "the job ended before 10 samples"
        assert w.reconnects >= 1
        assert w.job.state == pb.JOB_STATE_SUCCEEDED, w.job
        assert seqs == list(range(1, len(seqs) + 1))
        assert len(seqs) == c.job(job).sample_count
        assert len(c.results(job)) == len(seqs)


def test_cancel(service, client):
    job = client.submit_triaxial(**dict(LONG, seed=7))
    poll_until(lambda: client.job(job).state == pb.JOB_STATE_RUNNING, 120, "job running")
    cancelled = client.cancel(job)
    assert cancelled.cancel_requested or cancelled.state == pb.JOB_STATE_CANCELLED
    assert client.wait(job, timeout=60).state == pb.JOB_STATE_CANCELLED
    with pytest.raises(JobNotSucceeded) as e:
        client.results(job)
    assert e.value.job.state == pb.JOB_STATE_CANCELLED
    with pytest.raises(NotFound):
        client.cancel(10 ** 9)


def test_invalid_input_names_field_value_and_allowed_range(client):
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=120, sigma3=200)
    assert (e.value.field, e.value.value, e.value.keyword) == ("rd", "1.2", "rd")
    assert e.value.allowed and e.value.message == "rd = 1.2: allowed " + e.value.allowed
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=200, ec=0)
    assert (e.value.field, e.value.keyword) == ("material.contact_modulus_pa", "ec")
    assert e.value.value == "0" and e.value.allowed
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=200, cycles=[(30, 0.5)])  # beyond the final strain
    assert e.value.field.startswith("triaxial.cycles") and e.value.keyword == "cycles"
    # What demctl refuses before the server, the client refuses too, naming the keyword.
    with pytest.raises(InvalidArgument) as e:
        client.submit("triaxial", rd=50)
    assert e.value.keyword == "sigma3" and e.value.field == "sigma3_pa"
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=200, n_min=0.4)
    assert e.value.keyword == "n_min"
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=200, model="5R")
    assert e.value.keyword == "model"
    with pytest.raises(TypeError):
        client.submit_triaxial(rd=50, sigma3=200, no_such_flag=1)
    with pytest.raises(InvalidArgument) as e:
        client.submit_triaxial(rd=50, sigma3=20, sweep="bad name!")
    assert e.value.field == "sweep"


def test_sweep_checks_every_job_before_submitting(service, client):
    before = {s.name for s in client.sweeps()}
    with pytest.raises(InvalidArgument) as e:
        client.sweep(name="py-bad", rd=[40, 60], sigma3=[20, -1], **SMALL)
    assert e.value.field == "sigma3_pa"
    assert {s.name for s in client.sweeps()} == before  # nothing submitted
    sw = client.sweep(name="py-grid", rd=[40, 60], sigma3=[20, 30], **SMALL)
    assert sw.name == "py-grid" and len(sw.job_ids) == 4
    jobs = client.jobs(sweep="py-grid")
    got = sorted((round(100 * j.spec.rd), round(j.spec.sigma3_pa / 1e3)) for j in jobs)
    assert got == [(40, 20), (40, 30), (60, 20), (60, 30)]
    # The order: the last list keyword varies fastest.
    order = [(round(100 * client.job(i).spec.rd), round(client.job(i).spec.sigma3_pa / 1e3)) for i in sw.job_ids]
    assert order == [(40, 20), (40, 30), (60, 20), (60, 30)]
    for i in sw.job_ids:
        client.cancel(i)


def analytic_curve(points=201):
    """tests/test_campaign_service.cpp's analytic drained test: sigma3 20 kPa, eps1 to 4 % (fractions, Pa)."""
    eps1, q, eps_v = [], [], []
    for i in range(points):
        e = 0.04 * i / (points - 1)
        q_peak = 22e3 * e / (0.004 + e)
        eps1.append(e)
        q.append(q_peak * (1.0 - 0.15 * e / 0.04))
        eps_v.append(-0.4 * e + 12.0 * e * e)
    return eps1, q, eps_v


def test_experiments_and_a_campaign(service, client):
    eps1, q, eps_v = analytic_curve()
    e = client.import_experiment("py-analytic", sigma3=20, rd=50, eps1=eps1, q=q, eps_v=eps_v,
                                 strain_units="fraction", stress_units="Pa", source="analytic")
    assert e.sigma3_pa == 20e3 and e.rd == 0.5 and e.macro.e0_pa > 0
    assert "py-analytic" in [x.name for x in client.experiments()]
    assert len(client.experiment("py-analytic").points) == 201
    with pytest.raises(InvalidArgument) as bad:
        client.import_experiment("py-bad", sigma3=20, rd=150, eps1=eps1, q=q, eps_v=eps_v)
    assert (bad.value.field, bad.value.keyword) == ("experiment.rd", "rd")

    spec = client.campaign_spec("py-analytic", budget=4, ec=10, ang=0.6, elements=100, phi=30)
    assert spec.base.sample.spheres_per_element == 2  # the campaign's default start
    assert spec.settings.budget == 4 and spec.settings.candidates_per_round == 2
    with pytest.raises(InvalidArgument) as bad:
        client.calibrate("py-analytic", budget=5000)  # the server's (core's) limit
    assert (bad.value.field, bad.value.keyword) == ("settings.budget", "budget")
    with pytest.raises(InvalidArgument) as bad:
        client.calibrate("py-analytic", budget=0)  # 0 would mean the default on the wire
    assert bad.value.keyword == "budget"
    assert client.campaign_spec("py-analytic", passes=1).settings.max_passes == 1  # one pass of the four steps
    with pytest.raises(InvalidArgument) as bad:
        client.calibrate("py-analytic", passes=11)
    assert (bad.value.field, bad.value.keyword) == ("settings.max_passes", "passes")
    # Several experiments: a list of names, the first spec.experiment, the others more_experiments.
    e2 = client.import_experiment("py-analytic-40", sigma3=40, rd=50, eps1=eps1, q=q, eps_v=eps_v,
                                  strain_units="fraction", stress_units="Pa", source="analytic")
    assert e2.sigma3_pa == 40e3
    two = client.campaign_spec(["py-analytic", "py-analytic-40"], budget=4)
    assert two.experiment == "py-analytic" and list(two.more_experiments) == ["py-analytic-40"]
    assert list(client.campaign_spec(("py-analytic",)).more_experiments) == []
    for bad_names in ([], [3], 7):
        with pytest.raises(InvalidArgument) as bad:
            client.campaign_spec(bad_names)
        assert (bad.value.field, bad.value.keyword) == ("campaign.experiment", "experiment")
    with pytest.raises(InvalidArgument) as bad:  # the server refuses an experiment named twice
        client.calibrate(["py-analytic", "py-analytic-40", "py-analytic"], budget=4)
    assert bad.value.keyword == "experiment" and "py-analytic" in str(bad.value)
    several = client.calibrate(["py-analytic", "py-analytic-40"], budget=4, model="2R", ang=0.6, elements=100,
                               ec=10, phi=30, growth_rate=1e-3, inertial_number=5e-3)
    c2 = client.campaign(several)
    assert [x.name for x in c2.experiments] == ["py-analytic", "py-analytic-40"]
    assert [x.sigma3_pa for x in c2.experiments] == [20e3, 40e3]
    assert client.cancel_campaign(several).state == pb.CAMPAIGN_STATE_CANCELLED
    campaign = client.calibrate("py-analytic", budget=4, model="2R", ang=0.6, elements=100, ec=10, phi=30,
                                growth_rate=1e-3, inertial_number=5e-3)
    c = client.campaign(campaign)
    assert c.spec.experiment == "py-analytic" and c.state == pb.CAMPAIGN_STATE_RUNNING
    assert c.spec.base.rd == 0.5 and c.spec.base.sigma3_pa == 20e3
    assert campaign in [x.id for x in client.campaigns()]
    assert client.cancel_campaign(campaign).state == pb.CAMPAIGN_STATE_CANCELLED
