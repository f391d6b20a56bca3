"""Common random numbers (a study's ``pairing``): under ``replicate`` the W-M phases and the
random initial state of replicate r are the same in every grid cell and differ between
replicates; under ``instance`` every instance keeps its own draws, as before pairing existed."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from gearsweep.errors import StudyError
from gearsweep.kernels import inputs, rng, wm
from gearsweep.study.config.design import build_design
from gearsweep.study.config.studyfile import from_data, from_record, loads
from gearsweep.study.run.plan import with_sets

STUDY = """
name = "crn"
seed = 11
replicates = 3
{pairing}
[model]{model}
initial = "random"
te_amplitude = 4e-6
roughness_rms = 2e-6
[grid]
D = [1.2, 1.8]
load = [0.0, 150.0]
"""


def _study(*, pairing: str, model: str = "") -> str:
    return STUDY.format(pairing=pairing, model=model)


def _built(pairing: str):
    study = loads(_study(pairing=pairing))
    design = build_design(study)
    ids = np.arange(design.n)
    built = inputs.build(design.columns(ids), ids, precision="float64")
    _, cell, rep = design.ids(ids)
    return study, built, cell, rep


def _phase_angles(built) -> np.ndarray:
    """Angle of each combined W-M term (both gears have the same D and amplitude, so the angle
    depends on the phases only, not on D) [rad], shape [N, T]."""
    return np.arctan2(built.wm_s, built.wm_c)


def test_replicate_pairing_shares_the_draws_across_cells():
    study, built, cell, rep = _built("")
    assert study.pairing == "replicate"  # the default of a study
    ang = _phase_angles(built)
    dte0 = built.derived["dte_initial"]
    for r in range(3):
        rows = np.flatnonzero(rep == r)
        assert len(np.unique(cell[rows])) == 4
        assert np.abs(ang[rows] - ang[rows[0]]).max() < 1e-12
        np.testing.assert_allclose(dte0[rows], dte0[rows[0]], rtol=1e-9)
    first = [np.flatnonzero(rep == r)[0] for r in range(3)]
    assert len({float(dte0[i]) for i in first}) == 3
    assert not np.allclose(ang[first[0]], ang[first[1]])
    # the phases are those the counters give for (seed, replicate)
    cols = build_design(study).columns(np.arange(12))
    n, valid = wm.term_indices(cols["n_min"], cols["n_max"])
    phi = [2.0 * np.pi * rng.uniform(11, rep[:, None], s, n) for s in (1, 2)]
    want = np.arctan2(np.sin(phi[0]) + np.sin(phi[1]), np.cos(phi[0]) + np.cos(phi[1]))
    np.testing.assert_allclose(ang[valid], want[valid], rtol=0, atol=1e-9)


def test_instance_pairing_keys_by_the_instance_id():
    _, built, cell, rep = _built('pairing = "instance"')
    ids = rep * 4 + cell
    ang = _phase_angles(built)
    for r in range(3):
        rows = np.flatnonzero(rep == r)
        assert not np.allclose(ang[rows[0]], ang[rows[1]])
    # bit for bit the arrays of a build keyed by the instance ids (rng_key = -1 everywhere)
    study = loads(_study(pairing='pairing = "instance"'))
    cols = build_design(study).columns(ids)
    assert np.all(cols["rng_key"] == -1)
    again = inputs.build(cols, ids, precision="float64")
    assert again.wm_c.tobytes() == built.wm_c.tobytes()
    u = rng.uniform(11, ids[:, None], rng.STREAM_INITIAL, [0, 1])
    assert np.all(np.sign(built.derived["dte_initial"]) == np.sign(2.0 * u[:, 0] - 1.0))


def test_pairing_is_in_the_record_and_refused_when_unknown():
    study = loads(_study(pairing=""))
    assert study.to_dict()["pairing"] == "replicate"
    assert "pairing" not in loads(_study(pairing='pairing = "instance"')).to_dict()
    record = dict(study.to_dict())
    record.pop("pairing")  # a record written before pairing existed: instance keying
    assert from_record(record, "old").pairing == "instance"
    with pytest.raises(StudyError, match="pairing.*'cell'.*allowed 'replicate', 'instance'"):
        loads(_study(pairing='pairing = "cell"'))
    with pytest.raises(StudyError, match="rng_key.*pairing"):
        loads(_study(pairing="", model="\nrng_key = 2"))


def test_set_pairing_on_the_command_line():
    """``--set pairing=instance`` is a top-level name of the study file."""
    data = with_sets(tomllib.loads(_study(pairing="")), {"pairing": "instance"})
    assert from_data(data).pairing == "instance"
