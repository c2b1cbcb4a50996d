"""The contract between the rooms: the trial record's schema catches a renamed field on the way
in, an old log is read through its adapter, and the analysis meets a missing key as an error."""

from __future__ import annotations

import copy

import pytest

import controllers
from contract import records, topics
from contract.vocabulary import CONTROLLER_IDS, FAULT_CODES, JR3_RANGE
from trials.params import TrialParams
from trials.runner import trial_metadata
from trials.tasks import build, make_controller


@pytest.fixture(scope="module", params=["peg", "plate"])
def record(request) -> dict:
    setup = build(TrialParams(scene=request.param))
    return trial_metadata(setup, make_controller(setup).gains)


def test_the_runner_writes_records_of_this_version(record):
    assert record["schema_version"] == records.SCHEMA_VERSION
    assert records.check_trial_record(record) == record
    for name in records.SECTIONS:
        records.checked_section(record, name)


@pytest.mark.parametrize("section, key", [
    ("scene", "kind"), ("arm", "links"), ("sensor", "range"), ("trajectory", "duration_s"),
    ("task", "force_axes"), ("params", "controller"), ("physics", "dt"),
])
def test_a_renamed_or_missing_field_is_refused_naming_it(record, section, key):
    broken = copy.deepcopy(record)
    broken[section][f"{key}_renamed"] = broken[section].pop(key)
    with pytest.raises(records.RecordError, match=f"trial record {section}: '{key}' is a required property"):
        records.check_trial_record(broken)
    with pytest.raises(records.RecordError, match=f"'{key}' is a required property"):
        records.checked_section(broken, section)


def test_a_scene_needs_the_geometry_of_its_kind(record):
    broken = copy.deepcopy(record)
    geometry = "entry_y_m" if record["scene"]["kind"] == "peg" else "wall_y_m"
    del broken["scene"][geometry]
    with pytest.raises(records.RecordError, match=f"'{geometry}' is a required property"):
        records.checked_section(broken, "scene")


def test_a_version_0_record_is_read_through_its_adapter(record):
    old = copy.deepcopy(record)
    del old["schema_version"]
    old["sensor"]["range_"] = old["sensor"].pop("range")
    del old["arm"]["brake_nm"]
    adapted = records.adapt(old)
    assert adapted["sensor"]["range"] == record["sensor"]["range"] and adapted["arm"]["brake_nm"] is None
    for name in records.SECTIONS:
        records.checked_section(adapted, name)


def test_a_version_1_compliant_mount_gets_its_damping_ratio(record):
    """Version 1 stored a compliant mount's damping as a coefficient: 2 kg on 1e5 N/m at 50 N s/m is
    a damping ratio of 50 / (2 sqrt(1e5 x 2)) = 0.0559."""
    old = copy.deepcopy(record)
    old["schema_version"] = 1
    old["scene"]["mount"] = {"stiffness_n_per_m": 1e5, "damping_ns_per_m": 50.0, "mass_kg": 2.0}
    mount = records.checked_section(records.adapt(old), "scene")["mount"]
    assert mount["damping_ratio"] == pytest.approx(50.0 / (2 * (1e5 * 2.0) ** 0.5), rel=1e-12)
    assert mount["moving_mass_kg"] == 2.0
    old["scene"]["mount"] = {"stiffness_n_per_m": None, "damping_ns_per_m": 50.0, "mass_kg": 2.0}
    rigid = records.checked_section(records.adapt(old), "scene")["mount"]
    assert rigid["moving_mass_kg"] is None and rigid["damping_ratio"] == 0.0


def test_a_version_2_record_ran_on_chipmunk_without_rotors(record):
    """Version 2 held Chipmunk's settings flat in ``physics`` and named no engine."""
    old = copy.deepcopy(record)
    old["schema_version"] = 2
    old["physics"] = {"dt": 0.001, "substeps": 10, "iterations": 30, "collision_slop_m": 1e-7}
    del old["software"]["engine"], old["arm"]["rotor_inertia_kgm2"], old["params"]["engine"]
    adapted = records.adapt(old)
    assert adapted["params"]["engine"] == "chipmunk"
    assert adapted["physics"] == {"engine": "chipmunk", "version": old["software"]["pymunk"], "dt": 0.001,
                                  "substeps": 10, "solver": {"iterations": 30, "collision_slop_m": 1e-7}}
    assert adapted["software"]["engine"] == f"chipmunk {old['software']['pymunk']}"
    assert adapted["arm"]["rotor_inertia_kgm2"] == [0.0, 0.0, 0.0]
    for name in records.SECTIONS:
        records.checked_section(adapted, name)


def test_the_record_names_the_engine_that_ran(record):
    assert record["physics"]["engine"] == "chipmunk" and record["software"]["engine"].startswith("chipmunk ")
    setup = build(TrialParams(engine="mujoco"))
    mujoco = trial_metadata(setup, make_controller(setup).gains)
    assert mujoco["physics"]["engine"] == "mujoco" and mujoco["software"]["engine"] == f"mujoco {mujoco['physics']['version']}"
    assert mujoco["physics"]["solver"]["cone"] == "elliptic"


def test_a_record_of_an_unknown_version_is_refused(record):
    newer = records.SCHEMA_VERSION + 1
    with pytest.raises(records.RecordError, match=f"schema_version {newer}: this forcelab reads versions 0 to "
                                                  f"{records.SCHEMA_VERSION}"):
        records.adapt({**record, "schema_version": newer})


def test_outcome_records_are_checked():
    good = {"status": "diverged", "reason": "runaway", "stop_t_s": 1.2, "ticks": 1200, "sim_s": 1.2}
    assert records.check_outcome_record(good) == good
    with pytest.raises(records.RecordError, match="'failed' is not one of"):
        records.check_outcome_record({**good, "status": "failed"})


def test_the_analysis_meets_a_missing_key_as_an_error_not_a_default(record):
    """The peg's success needs the sensor's range from the record: without it, null with the
    contract's reason (it once fell back to a constant of its own)."""
    from analysis.trial import Trial

    broken = copy.deepcopy(record)
    del broken["sensor"]["range"]
    trial = Trial("t", {}, broken, None, "complete")
    with pytest.raises(Exception, match="trial record sensor: 'range' is a required property"):
        trial.meta("sensor", "range")
    assert Trial("t", {}, record, None, "complete").meta("sensor", "range") == list(JR3_RANGE)


def test_the_rooms_agree_with_the_contract():
    assert controllers.CONTROLLERS == CONTROLLER_IDS
    assert controllers.FAULT_CODES == FAULT_CODES
    assert topics.CONTROLLER_STATUS_SCHEMA["properties"]["fault"]["enum"] == ["", *FAULT_CODES]
    assert set(topics.TOPIC_SCHEMAS) == set(topics.TOPIC_FIELDS)
    for topic, fields in topics.TOPIC_FIELDS.items():
        assert tuple(topics.TOPIC_SCHEMAS[topic]["properties"]) == fields, topic
