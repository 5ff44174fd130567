"""Leave-one-trial-out cross-validation: its arithmetic on small fake matrices, and a short
run on three BROAD trials with two candidates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from otolith import bench_broad, broad_cv, peers
from otolith.broad_cv import CV_STAGES, Stage, candidates, cross_validate, leave_one_out, select, summarise_ratios

EXACT = 1e-12


def test_held_out_trial_is_scored_by_the_pick_of_the_others():
    # 3 candidates x 4 trials. Candidate 1 is best on trials 0-2; candidate 2 wins trial 3 by a
    # lot, so much that it would win the all-trial mean of logs only with trial 3 in.
    s = np.array([
        [1.0, 1.0, 1.0, 1.0],
        [0.5, 0.5, 0.5, 2.0],
        [0.9, 0.9, 0.9, 0.01],
    ])
    held_out, picked, criterion = leave_one_out([s], default_index=0)
    logs = np.log(s)
    assert criterion == pytest.approx(logs.mean(axis=1), abs=EXACT)
    assert picked == int(np.argmin(logs.mean(axis=1))) == 2
    # Without trial 3, candidate 1 wins; without any of trials 0-2, candidate 2 still wins.
    assert held_out.tolist() == [2, 2, 2, 1]
    for t in range(4):
        others = np.delete(logs, t, axis=1).mean(axis=1)
        assert held_out[t] == int(np.argmin(others))


def test_filters_are_selected_jointly_and_ties_go_to_the_defaults():
    nine = np.array([[2.0, 2.0], [1.0, 1.0]])
    six = np.array([[1.0, 1.0], [4.0, 4.0]])  # candidate 1 halves 9D but quadruples 6D
    held_out, picked, criterion = leave_one_out([nine, six], default_index=0)
    assert picked == 0 and held_out.tolist() == [0, 0]
    assert criterion[1] - criterion[0] == pytest.approx(0.5 * (math.log(0.5) + math.log(4.0)), abs=EXACT)
    # An exact tie goes to the defaults whatever their index.
    tie = np.array([[1.0, 2.0], [2.0, 1.0]])
    assert leave_one_out([tie], default_index=1)[1] == 1
    assert leave_one_out([tie], default_index=0)[1] == 0


def test_a_failed_run_disqualifies_its_candidate_where_it_counts():
    s = np.array([[1.0, 1.0, 1.0], [0.5, np.nan, 0.5]])
    held_out, picked, criterion = leave_one_out([s], default_index=0)
    assert math.isinf(criterion[1]) and picked == 0
    assert held_out.tolist() == [0, 1, 0]  # only the fold that holds out the failure may pick it


def test_ratio_summary():
    scores = {"a": 2.0, "b": 0.5, "c": None}
    reference = {"a": 1.0, "b": 1.0, "c": 1.0}
    s = summarise_ratios(scores, reference)
    assert s["ratio_to_vqf"] == {"a": 2.0, "b": 0.5, "c": None}
    assert s["geomean_ratio_to_vqf"] == pytest.approx(1.0, abs=EXACT)
    assert s["worst_ratio_to_vqf"] == 2.0 and s["worst_trial"] == "a" and s["n_trials"] == 2
    assert s["mean_score_deg"] is None  # a trial without a score makes the mean undefined


def test_candidate_grid_holds_the_defaults():
    defaults = {"tilt": {"time_constant_s": 1.0}, "yaw": {"time_constant_s": 20.0}}
    found, default_index = candidates({"tilt.time_constant_s": (0.5, 1.0), "yaw.time_constant_s": (20.0,)}, defaults)
    assert found[default_index] == {"tilt.time_constant_s": 1.0, "yaw.time_constant_s": 20.0} and len(found) == 2
    with pytest.raises(ValueError, match="does not hold the current default"):
        candidates({"tilt.time_constant_s": (0.5, 2.0)}, defaults)
    with pytest.raises(ValueError, match="not a parameter"):
        candidates({"tilt.no_such_knob": (1.0,)}, defaults)
    assert broad_cv.nested_params({"tilt.time_constant_s": 2.0, "max_dt_s": 0.2}) == {
        "tilt": {"time_constant_s": 2.0}, "max_dt_s": 0.2}


def test_the_project_stages_are_small_and_hold_the_real_defaults():
    knobs = []
    for stage in CV_STAGES:  # each checked against otolith.default_params()
        found, default_index = candidates(stage.grid)
        size = len(found) if stage.search == "product" else 1 + sum(len(v) - 1 for v in stage.grid.values())
        assert size <= 30, stage.name
        assert len({json.dumps(c, sort_keys=True) for c in found}) == len(found)
        knobs += list(stage.grid)
    assert len(knobs) == len(set(knobs)), "a knob belongs to one stage"
    assert any(k.startswith("yaw.") for k in knobs), "the yaw design constants are cross-validated"


class FakeRuns:
    """Scores from a formula instead of tracker runs (``select`` needs only ``ensure`` and
    ``scores``); counts the distinct parameter sets asked for."""

    def __init__(self, score):
        self.score, self.asked = score, set()

    def ensure(self, pairs):
        for f, params in pairs:
            self.asked.add((f, json.dumps(params, sort_keys=True)))

    def scores(self, f, params):
        return np.array([self.score(f, params, t) for t in range(4)], dtype=float)


def test_stages_are_chosen_in_order_and_coordinate_descent_goes_knob_by_knob():
    shared = Stage("shared", {"a": (1.0, 2.0)})
    yaw = Stage("yaw", {"b": (0.0, 1.0, 2.0), "c": (0.0, 5.0)}, filters=("otolith_9d",), search="coordinate")
    defaults = {"a": 1.0, "b": 0.0, "c": 0.0}

    def score(f, p, t):
        # 6D prefers a = 2 everywhere; 9D prefers b = 1 given a = 2, and c = 5 always but on trial 3.
        six = 1.0 if p["a"] == 2.0 else 2.0
        if f == "otolith_6d":
            return six
        nine = 1.0 + abs(p["b"] - (1.0 if p["a"] == 2.0 else 2.0))
        return nine * (0.5 if p["c"] == 5.0 and t != 3 else 1.0) * (4.0 if p["c"] == 5.0 and t == 3 else 1.0)

    runs = FakeRuns(score)
    everything = np.ones(4, dtype=bool)
    assert select([shared, yaw], runs, everything, defaults) == {"a": 2.0, "b": 1.0, "c": 5.0}
    without_3 = everything.copy()
    without_3[3] = False
    assert select([shared, yaw], runs, without_3, defaults)["c"] == 5.0
    only_3 = ~without_3
    assert select([shared, yaw], runs, only_3, defaults)["c"] == 0.0
    # the yaw stage ran 9D only
    assert not any(f == "otolith_6d" and json.loads(p)["b"] != 0.0 for f, p in runs.asked)


def test_three_broad_trials_two_candidates(broad_dir, monkeypatch, tmp_path):
    if peers.status()["vqf_6d"] != "installed":
        pytest.skip("peer vqf_6d not installed (pip install vqf)")
    from otolith.broad import list_trials

    available, _ = list_trials(broad_dir)
    chosen = available[:3]
    stages = [Stage("tilt", {"tilt.average_time_constant_s": (2.0, 3.0)}),
              Stage("yaw", {"yaw.time_constant_s": (20.0, 40.0)}, filters=("otolith_9d",), search="coordinate")]
    monkeypatch.setattr(broad_cv, "CV_STAGES", tuple(stages))
    result = bench_broad.run_broad_bench(broad_dir, ["otolith_9d", "otolith_6d", "vqf_9d", "vqf_6d"],
                                         trials=chosen, progress=False)
    cv = cross_validate(broad_dir, chosen, {p: {t: result["trials"][t][p]["score_deg"] for t in chosen}
                                            for p in ("vqf_9d", "vqf_6d")}, stages=stages, progress=False)
    runs = {(r["filter"], json.dumps(r["params"], sort_keys=True)): r["scores"] for r in cv["runs"]}
    for f in ("otolith_9d", "otolith_6d"):
        for t in chosen:
            # The defaults' run is the ordinary run.
            assert runs[(f, "{}")][t] == pytest.approx(result["trials"][t][f]["score_deg"], abs=1e-9)
            entry = cv["trials"][t][f]
            params = {k: v for k, v in cv["trials"][t]["params"].items() if f == "otolith_9d" or not k.startswith("yaw.")}
            assert entry["score_deg"] == runs[(f, json.dumps(params, sort_keys=True))][t]
            vqf = result["trials"][t][bench_broad.reference_filter(f)]["score_deg"]
            assert entry["ratio_to_vqf"] == pytest.approx(entry["score_deg"] / vqf, abs=EXACT)
            assert result["trials"][t][f]["ratio_to_vqf"] == pytest.approx(
                result["trials"][t][f]["score_deg"] / vqf, abs=EXACT)
        summary = cv["filters"][f]["cross_validated"]
        ratios = [cv["trials"][t][f]["ratio_to_vqf"] for t in chosen]
        assert summary["worst_ratio_to_vqf"] == max(ratios)
        assert summary["geomean_ratio_to_vqf"] == pytest.approx(math.exp(np.mean(np.log(ratios))), abs=EXACT)
    assert result["filters"]["vqf_9d"]["geomean_ratio_to_vqf"] == 1.0
    result["cv"] = cv
    json.dumps(result, allow_nan=False)
    assert "cross-validated" in bench_broad.format_tables(result)
    png = broad_cv.write_ratio_plot(result, tmp_path / "ratios.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_cross_validation_at_each_start_offset_runs_on_the_same_samples(broad_dir, monkeypatch, tmp_path):
    if peers.status()["vqf_6d"] != "installed":
        pytest.skip("peer vqf_6d not installed (pip install vqf)")
    from otolith.broad import list_trials

    chosen = list_trials(broad_dir)[0][:3]
    stages = (Stage("yaw", {"yaw.time_constant_s": (20.0, 40.0)}, filters=("otolith_9d",), search="coordinate"),)
    monkeypatch.setattr(broad_cv, "CV_STAGES", stages)
    result = bench_broad.run_broad_bench(broad_dir, ["otolith_9d", "vqf_9d"], trials=chosen, progress=False)
    bench_broad.add_cross_validation(result, progress=False)
    bench_broad.add_start_offsets(result, [0, 50], progress=False)
    by_offset = result["start_offsets"]["cross_validated"]
    assert by_offset["0"]["otolith_9d"] == result["cv"]["filters"]["otolith_9d"]["cross_validated"]
    dropped = by_offset["50"]["otolith_9d"]
    # Its VQF is VQF on the same samples, and so is otolith with the defaults: the offset's
    # cross-validated figures are those of the trials without their first 50 samples.
    reference = [result["start_offsets"]["scores"]["vqf_9d"][t]["50"] for t in chosen]
    assert dropped["mean_reference_deg"] == pytest.approx(np.mean(reference), abs=EXACT)
    assert dropped["mean_score_deg"] != result["cv"]["filters"]["otolith_9d"]["cross_validated"]["mean_score_deg"]
    assert "cross-validated at each offset" in bench_broad.format_start_offsets(result)
    json.dumps(result, allow_nan=False)
    # The ratio plot's bar per trial spans the offsets' cross-validated ratios.
    ranges = broad_cv.ratio_ranges_over_offsets(result, "otolith_9d")
    for t in chosen:
        ratios = [by_offset[k]["otolith_9d"]["ratio_to_vqf"][t] for k in ("0", "50")]
        assert ranges[t] == (min(ratios), max(ratios))
    assert broad_cv.ratio_ranges_over_offsets(result, "otolith_6d") is None  # not cross-validated here
    png = broad_cv.write_ratio_plot(result, tmp_path / "ratios.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_cv_on_synthetic_trials(tmp_path):
    from test_bench_broad import write_synthetic_broad

    from otolith.cli import main

    (tmp_path / "broad").mkdir()
    data = write_synthetic_broad(tmp_path / "broad")
    out = tmp_path / "bench.json"
    png = tmp_path / "ratios.png"
    status = main(["bench", "broad", "--data", str(data), "--filters", "otolith_9d,otolith_6d", "--cv", "--quiet",
                   "--json", str(out), "--ratio-plot", str(png)])
    assert status == 0
    result = json.loads(out.read_text())
    cv = result["cv"]
    assert [s["name"] for s in cv["stages"]] == [s.name for s in broad_cv.CV_STAGES]
    assert set(cv["filters"]) == {"otolith_9d", "otolith_6d"}
    for trial, entry in cv["trials"].items():
        assert set(entry["params"]) <= set(cv["defaults"])
        assert entry["otolith_9d"]["ratio_to_vqf"] is None  # VQF not run: no ratio
    assert all(len(r["scores"]) == len(cv["trials"]) for r in cv["runs"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
