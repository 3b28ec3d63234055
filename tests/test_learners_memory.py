"""Memory per environment (driftlab.learners.memory): one model per floor, restored on return, kept
by the model store."""

from __future__ import annotations

import numpy as np
import pytest

from driftlab.errors import DriftlabError
from driftlab.learners import FloorMemory, learner_from_dict, make_learner
from driftlab.learners.checks import check_learner
from driftlab.model_store import ModelStore


@pytest.mark.parametrize("base", ["iam", "kalman", "bocpd", "bocpd-t", "heading", "atc"])
def test_floor_memory_keeps_the_contract_with_any_base(base):
    params = {"training_size": 3} if base == "atc" else {}
    check_learner(FloorMemory(base=base, base_params=params))


def floors_run(learner, rng, reps=500):
    """Carpet (bias (2, −1)), PVC (bias (−6, 3)), carpet again: 40 samples each, σ = 1.
    Returns the error of the correction at each step against the floor's bias, ``(120, reps)``."""
    bias = {"carpet": np.array([2.0, -1.0]), "pvc": np.array([-6.0, 3.0])}
    learner.reset(reps)
    out = []
    for floor in ("carpet", "pvc", "carpet"):
        if isinstance(learner, FloorMemory):
            learner.set_floor(floor)
        for _ in range(40):
            c = learner.update(bias[floor] + rng.normal(0.0, 1.0, (reps, 2)))
            out.append(np.linalg.norm(c - bias[floor], axis=-1))
    return np.array(out)


def test_back_on_a_known_floor_the_robot_gets_that_floors_model():
    """After PVC, at the first carpet sample the memory's correction is carpet's mean of 41 samples
    (error ~ σ √(2/41) ≈ 0.2); a single Kalman filter, 9 cm away after 40 of PVC's, sees a jump and
    takes the carpet sample nearly whole: its error is about that of one sample, σ √2 ≈ 1.4."""
    rng = np.random.default_rng(0)
    memory = floors_run(FloorMemory(base="kalman"), rng)
    plain = floors_run(make_learner("kalman"), np.random.default_rng(0))
    assert memory[80].mean() < 0.5 < 1.0 < plain[80].mean()
    assert memory[80:].mean() < 0.5 * plain[80:].mean()


def test_streams_on_different_floors_keep_their_own_models():
    memory = FloorMemory(base="iam").reset(2)
    memory.set_floor(np.array(["carpet", "pvc"], dtype=object))
    memory.update(np.array([[10.0, 0.0], [0.0, 10.0]]))
    memory.set_floor("carpet", mask=np.array([False, True]))  # robot 1 moves to carpet: a fresh model there
    np.testing.assert_allclose(memory.correction, [[1.0, 0.0], [0.0, 0.0]])
    assert memory.floor.tolist() == ["carpet", "carpet"] and memory.floors == ["default", "carpet", "pvc"]
    memory.set_floor("pvc", mask=np.array([False, True]))  # and back: its PVC model
    np.testing.assert_allclose(memory.correction, [[1.0, 0.0], [0.0, 1.0]])


def test_bad_floors_are_one_line_errors():
    memory = FloorMemory().reset(2)
    with pytest.raises(DriftlabError, match="floor label must be a non-empty string"):
        memory.set_floor("")
    with pytest.raises(DriftlabError, match="mask must have shape"):
        memory.set_floor("pvc", mask=np.ones(3, bool))
    with pytest.raises(DriftlabError, match="no model of floor 'mat'"):
        memory.floor_model("mat")
    with pytest.raises(DriftlabError, match="base must be a registered learner"):
        FloorMemory(base="thesis")


def test_the_model_store_keeps_one_model_per_floor(tmp_path):
    rng = np.random.default_rng(1)
    memory = FloorMemory(base="bocpd").reset(1)
    for floor, bias in (("carpet", [2.0, -1.0]), ("pvc", [-6.0, 3.0])):
        memory.set_floor(floor)
        for _ in range(30):
            memory.update(np.array([bias]) + rng.normal(0.0, 0.5, (1, 2)))
    store = ModelStore(tmp_path / "models.sqlite")
    assert store.save_floors("GPR", memory) == ["carpet", "pvc"]
    rows = {m.floor: m for m in store.list()}
    assert set(rows) == {"carpet", "pvc"} and rows["pvc"].learner == "bocpd"
    # the next run: a fresh memory, restored from the store, continues on each floor
    again = FloorMemory(base="bocpd").reset(1)
    assert sorted(store.load_floors("GPR", again)) == ["carpet", "pvc"]
    for floor in ("carpet", "pvc"):
        memory.set_floor(floor)
        again.set_floor(floor)
        np.testing.assert_allclose(again.correction, memory.correction, rtol=1e-12)
    # and the whole memory round-trips as one learner too
    restored = learner_from_dict(again.to_dict())
    np.testing.assert_allclose(restored.correction, again.correction)
    assert restored.floor.tolist() == ["pvc"]


def detected_floors_run(learner, rng, reps=300):
    """Carpet, PVC, carpet, PVC (40 samples each, σ = 1) without floor labels: the error of the
    correction against each floor's bias, ``(160, reps)``."""
    bias = {"carpet": np.array([2.0, -1.0]), "pvc": np.array([-6.0, 3.0])}
    learner.reset(reps)
    out = []
    for floor in ("carpet", "pvc", "carpet", "pvc"):
        for _ in range(40):
            c = learner.update(bias[floor] + rng.normal(0.0, 1.0, (reps, 2)))
            out.append(np.linalg.norm(c - bias[floor], axis=-1))
    return np.array(out)


@pytest.mark.parametrize("base", ["kalman", "iam"])
def test_a_detected_change_moves_the_robot_to_the_floor_it_is_on(base):
    """Without labels, the memory finds the changes: PVC becomes a detected floor, and back on
    carpet the robot gets its carpet model again — so over the returns it beats its base learner,
    which re-learns every floor; most robots end on the same detected floor (PVC's) and few
    floors are made up by false alarms."""
    memory = FloorMemory(base=base, detect=True)
    with_memory = detected_floors_run(memory, np.random.default_rng(2))
    plain = detected_floors_run(make_learner(base), np.random.default_rng(2))
    assert with_memory[80:].mean() < 0.9 * plain[80:].mean()
    labels, counts = np.unique(memory.floor, return_counts=True)
    assert labels[counts.argmax()].startswith("detected-") and counts.max() > 0.85 * 300
    assert len(memory.floors) <= 12


def test_false_alarms_on_an_unchanging_floor_move_no_robot():
    memory = FloorMemory(base="kalman", detect=True).reset(500)
    rng = np.random.default_rng(3)
    for _ in range(300):
        memory.update(np.array([2.0, -1.0]) + rng.normal(0.0, 1.0, (500, 2)))
    assert memory._detector.changes.sum() > 10  # the CUSUM did raise false alarms
    assert (memory.floor == "default").mean() > 0.97


def test_detection_keeps_the_contract_and_needs_an_offset_learner():
    check_learner(FloorMemory(base="kalman", detect=True))
    with pytest.raises(DriftlabError, match="detect needs an offset base learner"):
        FloorMemory(base="heading", detect=True)


def test_models_list_shows_each_learners_correction_in_its_own_units(tmp_path):
    from click.testing import CliRunner

    from driftlab.cli import cli

    store = ModelStore(tmp_path / "models.sqlite")
    heading = make_learner("heading", prior_samples=0.0).reset(1)
    heading.update([[0.0, -5.0]], command=[[50.0, 0.0]])
    offset = make_learner("iam").reset(1)
    offset.update([[10.0, -20.0]])
    store.save("GPR", "carpet", heading)
    store.save("YRB", "carpet", offset)
    store.close()
    result = CliRunner().invoke(cli, ["models", "list"], env={"DRIFTLAB_HOME": str(tmp_path)})
    assert result.exit_code == 0, result.output
    rows = {line.split()[0]: line for line in result.stdout.splitlines()[1:]}
    assert "turn +0.0997 rad, k-1 +0.0050" in rows["GPR"] and "px" not in rows["GPR"]
    assert "(+1.00, -2.00) px" in rows["YRB"]
