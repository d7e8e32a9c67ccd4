"""Online learning: warm-started refits, BALD, whole correction sessions on a toy stream, and the
experiment end to end on a few generated simulated scenes."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax import gp, online

CONFIG = gp.GPConfig(num_inducing=32, steps=300)


def _toy(n=32, d=4, seed=0):
    x = jax.random.normal(jax.random.key(seed), (n, d))
    return x, (x[:, 0] > 0).astype(jnp.float32)


def _scratch(x, y, mask, steps):
    return online.refit(online.prior_model(x, mask, CONFIG), x, y, mask, CONFIG, steps)


def test_warm_update_equals_refit_from_scratch():
    x, y = _toy()
    xt = jax.random.normal(jax.random.key(1), (200, 4))
    first, grown = jnp.arange(32) < 20, jnp.arange(32) < 30
    previous = _scratch(x, y, first, 150)
    reference = _scratch(x, y, grown, 600)

    def error(model):
        return float(jnp.max(jnp.abs(gp.predict(model, xt)[0] - gp.predict(reference, xt)[0])))

    warm = online.refit(previous, x, y, grown, CONFIG, 150)
    assert error(warm) < 0.03
    # Warm starting is the point: at equal steps it is far closer than a cold start (measured with
    # the shared-lengthscale default: 0.014 vs 0.129 at 150 steps, 0.084 vs 0.249 at 50).
    assert error(warm) < 0.3 * error(_scratch(x, y, grown, 150))
    assert error(online.refit(previous, x, y, grown, CONFIG, 50)) < 0.5 * error(_scratch(x, y, grown, 50))


def test_new_slots_start_at_the_previous_posterior():
    # Zero steps on the grown label set: old labels' predictions are exactly the previous model's.
    x, y = _toy()
    first, grown = jnp.arange(32) < 20, jnp.arange(32) < 30
    previous = _scratch(x, y, first, 100)
    extended = online.refit(previous, x, y, grown, CONFIG, 0)
    np.testing.assert_allclose(gp.predict(extended, x[:20])[1], gp.predict(previous, x[:20])[1], atol=1e-4)
    np.testing.assert_allclose(gp.predict(extended, x[:20])[2], gp.predict(previous, x[:20])[2], rtol=1e-3, atol=1e-5)


def test_no_labels_keeps_the_prior_and_capacity_is_checked():
    x, y = _toy()
    none = jnp.zeros(32, bool)
    prior = online.prior_model(x, none, CONFIG)
    after = online.refit(prior, x, y, none, CONFIG, 20)
    prob, mean, var = gp.predict(after, x)
    np.testing.assert_allclose(prob, 0.5, atol=1e-6)
    np.testing.assert_allclose(var, CONFIG.variance, rtol=1e-3)  # + jitter
    with pytest.raises(ValueError, match="capacity <= GPConfig.num_inducing"):
        online.prior_model(jnp.zeros((40, 4)), jnp.ones(40, bool), CONFIG)


def test_bald_matches_monte_carlo_mutual_information():
    f = jax.random.normal(jax.random.key(2), (200_000,))

    def entropy(p):
        p = jnp.clip(p, 1e-6, 1 - 1e-6)
        return -p * jnp.log(p) - (1 - p) * jnp.log1p(-p)

    for m, v in [(0.0, 1.0), (1.0, 0.5), (0.0, 4.0), (-1.5, 2.0)]:
        p = jax.scipy.stats.norm.cdf(m + np.sqrt(v) * f)
        mc = entropy(jnp.mean(p)) - jnp.mean(entropy(p))
        assert float(online.bald(jnp.asarray(m), jnp.asarray(v))) == pytest.approx(float(mc), abs=0.01)
    # No latent uncertainty, no information, however close to 1/2 the probability is.
    assert float(online.bald(jnp.asarray(0.0), jnp.asarray(1e-8))) < 1e-4
    grid = online.bald(jnp.zeros(4), jnp.asarray([0.1, 0.5, 1.0, 3.0]))
    assert bool(jnp.all(jnp.diff(grid) > 0))


def test_the_query_is_the_most_uncertain_valid_candidate_ties_at_random():
    valid = jnp.arange(10) != 3
    variance = jnp.asarray([0.1, 0.5, 0.2, 9.0, 3.0, 0.1, 0.1, 0.1, 0.1, 0.1])
    assert int(online.query_choice(jnp.zeros(10), variance, valid, jax.random.key(0))) == 4  # 3 is not valid
    # Before the first label every candidate is as uncertain as the next: not always the generator's first.
    picks = {int(online.query_choice(jnp.zeros(10), jnp.ones(10), valid, jax.random.key(i))) for i in range(40)}
    assert len(picks) >= 6 and 3 not in picks


def _toy_problem(s=18, c=8, d=3, seed=0):
    """Scenes whose good candidates are those with code[0] > 0.3; candidates sit 50 px apart."""
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(s, c, d)).astype(np.float32)
    good = codes[..., 0] > 0.3
    poses = np.zeros((s, c, 3), np.float32)
    poses[..., 0], poses[..., 1] = 40 + 50 * np.arange(c), 100
    k = good.sum(1).max()
    positives, pmask = np.zeros((s, k, 5), np.float32), np.zeros((s, k), bool)
    pcodes = np.zeros((s, k, d), np.float32)
    for i in range(s):
        j = np.nonzero(good[i])[0]
        positives[i, : len(j)] = np.c_[poses[i, j], np.full(len(j), 40.0), np.full(len(j), 38.0)]
        pmask[i, : len(j)], pcodes[i, : len(j)] = True, codes[i, j]
    cmask = np.ones((s, c), bool)
    cmask[-1, 5:] = False  # a scene with fewer candidates (padding)
    return online.OnlineProblem(codes, poses, cmask, positives, pmask, pcodes), good


def _toy_sessions():
    """3 streams of the toy problem's scenes 8-17 and 2 padding steps, each tested on scenes 0-7."""
    streams = np.stack([np.random.default_rng(r).permutation(np.arange(8, 18)) for r in range(3)])
    return np.concatenate([streams, np.full((3, 2), -1)], axis=1), np.tile(np.arange(8), (3, 1))


def _session_config(**modes) -> online.OnlineConfig:
    # One shape and one config for every toy session, so that their modes share one compiled session.
    return online.OnlineConfig(gp=gp.GPConfig(num_inducing=36), refit_steps=40, **modes)


@pytest.mark.parametrize("active", [False, True])
def test_sessions_learn_from_corrections(active):
    problem, good = _toy_problem()
    streams, tests = _toy_sessions()  # padding steps change nothing
    trace = online.run_sessions(problem, streams, tests, _session_config(active=active), seed=0)
    s = streams.shape[1]
    assert trace.n_labels.shape == trace.corrections.shape == trace.test_score.shape == (3, s + 1)
    assert trace.accepted.shape == (3, s)
    assert np.all(np.diff(trace.n_labels, axis=1) >= 0) and np.all(trace.n_labels[:, 0] == 0)
    wrong = np.diff(trace.corrections, axis=1)
    live = streams >= 0
    np.testing.assert_array_equal(wrong + trace.accepted, live.astype(int))
    # A correction is the wrong grasp (negative) + one positive when the scene has any; a query is one more.
    has_positive = np.concatenate([good.any(1), [False]])[streams]
    expected = wrong * (1 + has_positive) + (live if active else 0)
    np.testing.assert_array_equal(np.diff(trace.n_labels, axis=1), expected)
    np.testing.assert_array_equal(trace.test_score[:, -1], trace.test_score[:, -3])  # the two padding steps
    # Learning: from chance (~35% of the candidates are good) to well above it.
    assert trace.test_score[:, 0].mean() < 0.5
    assert trace.test_score[:, -1].mean() > trace.test_score[:, 0].mean() + (0.4 if active else 0.15)
    # The labels handed back are the ones counted, with their signs.
    assert np.array_equal(trace.label_mask.sum(1), trace.n_labels[:, -1])
    assert np.all(trace.label_y[~trace.label_mask] == 0)


@pytest.mark.parametrize("expert_positive", ["candidate", "label"])
def test_a_correction_adds_the_configured_kind_of_positive(expert_positive):
    problem, good = _toy_problem()
    # Rectangle codes unlike any candidate's: each positive label then tells its origin.
    problem = dataclasses.replace(problem, positive_codes=problem.positive_codes + 10.0)
    streams, tests = _toy_sessions()
    trace = online.run_sessions(problem, streams, tests, _session_config(expert_positive=expert_positive), seed=1)
    right = problem.cand_codes[8:18][good[8:18]]
    rectangles = problem.positive_codes[8:18][problem.positives_mask[8:18]]
    source = right if expert_positive == "candidate" else rectangles
    for r in range(len(streams)):
        positive = trace.label_mask[r] & (trace.label_y[r] > 0.5)
        assert positive.sum() == np.diff(trace.corrections[r]).sum() > 0
        given = trace.label_codes[r][positive]
        # Every positive given is one of the right candidates (or one of the rectangles) of the stream.
        assert np.all(np.min(np.abs(given[:, None] - source[None]).max(-1), axis=1) < 1e-6)


@pytest.mark.parametrize("stream_selection", gp.SELECTION_RULES)
def test_the_stream_executes_by_its_own_rule_not_the_test_rule(stream_selection):
    # Candidate 0: likely positive but uncertain; 1: a little less likely, nearly certain; 2: invalid.
    prob, mean, var = jnp.array([0.9, 0.6, 1.0]), jnp.array([3.0, 0.5, 9.0]), jnp.array([4.0, 0.01, 0.0])
    valid = jnp.array([True, True, False])
    assert gp.selection_key(prob, mean, var, 1, gp.GPConfig(selection="lcb"))[:2].argmax() == 1
    for test_rule in gp.SELECTION_RULES:
        config = online.OnlineConfig(gp=gp.GPConfig(selection=test_rule), stream_selection=stream_selection)
        index = online.stream_choice(prob, mean, var, 1, valid, jax.random.key(0), config)
        assert int(index) == {"probability": 0, "lcb": 1}[stream_selection]


@pytest.mark.parametrize("field", ["expert_positive", "stream_selection"])
def test_online_config_rejects_unknown_choices(field):
    with pytest.raises(ValueError, match=rf"OnlineConfig.{field}: got 'best'; expected one of \("):
        online.OnlineConfig(**{field: "best"})


def test_run_sessions_rejects_bad_input():
    problem, _ = _toy_problem()
    config = online.OnlineConfig(gp=gp.GPConfig(num_inducing=16))
    with pytest.raises(ValueError, match="needs 30 label slots"):
        online.run_sessions(problem, np.zeros((1, 10)), np.zeros((1, 3)), config)
    with pytest.raises(ValueError, match="streams hold scene index"):
        online.run_sessions(problem, np.full((1, 2), 99), np.zeros((1, 3)), config)
    with pytest.raises(ValueError, match=r"expected \(R, S\) and \(R, T\)"):
        online.run_sessions(problem, np.zeros(4), np.zeros((1, 3)), config)


MODES = ("offline (random labels)", "corrections", "corrections + active (BALD)")


@pytest.fixture(scope="module")
def sim_root(menagerie_root, tmp_path_factory):
    """6 simulated scenes, 2 views of each of 3 objects: 3 test scenes (one per object), a pool of 3."""
    from lgps_jax.sim.dataset import DatasetConfig, write_dataset
    from lgps_jax.sim.drop import DropConfig
    from lgps_jax.sim.objects import make_object

    root = tmp_path_factory.mktemp("online_sim")
    objects = (make_object("hammer", 0), make_object("mug", 1), make_object("hammer", 1))
    write_dataset(root, DatasetConfig(n_scenes=6, drop=DropConfig(settle_time=0.5)), objects, menagerie_root=menagerie_root)
    return root


def test_online_experiment_on_a_simulated_dataset(sim_root, tmp_path, capsys):
    from experiments import online as experiment
    from lgps_jax.sweep import ALL

    out = tmp_path / "results"
    experiment.main(["--root", str(sim_root), "--tiny", "--replicates", "2", "--gp-steps", "20", "--refit-steps", "5",
                     "--size-groups", "1", "--candidates", str(tmp_path / "candidates.npz"), "--out", str(out)])
    # The kind is read from the files: the sim names, so Cornell's online.json is never overwritten.
    assert sorted(p.name for p in out.iterdir()) == ["online_sim.json", "online_sim.png"]
    saved = json.loads((out / "online_sim.json").read_text())
    assert set(saved) == {*MODES, "_meta"}
    meta = saved["_meta"]
    assert (meta["dataset"], meta["n_scenes"], meta["budget_step"], meta["stream_length"]) == ("sim", 6, 4, 3)
    assert meta["size_groups"] == 1  # the offline curve's fits, padded to one size
    # Every 2 labels up to 20 (where the 80% level is crossed), then the step of 4.
    assert meta["budgets"][:6] == [0, 2, 4, 6, 8, 10] and meta["budgets"][-1] == ALL
    assert (meta["online_hyperparameters"], meta["expert_positive"], meta["stream_selection"]) == (
        "fixed", "label", "probability")
    for mode in MODES:
        r = saved[mode]
        labels, mean, std = (np.asarray(r[k]) for k in ("labels", "score_mean", "score_std"))
        assert len(labels) == len(mean) == len(std) > 1 and labels[0] == 0
        assert np.all(np.diff(labels) >= 0)
        assert np.all((mean >= 0) & (mean <= 100)) and np.all((std >= 0) & (std <= 50))
        # 3 test scenes x 2 replicates: every mean is a whole number of right scenes out of 6.
        np.testing.assert_allclose(mean * 6 / 100, np.round(mean * 6 / 100), atol=1e-4)
    # The expert is the rule: every simulated view has positives, so a correction is always 2 labels;
    # with BALD each of the 3 stream scenes adds one query.
    for mode, queries in (("corrections", 0), ("corrections + active (BALD)", 3)):
        r = saved[mode]
        np.testing.assert_array_equal(r["final_labels"], 2 * np.asarray(r["final_corrections"]) + queries)
        assert r["labels"][-1] == min(r["final_labels"])
    # The printout tells the curve's last point (every replicate) from the streams' ends (final_score).
    printed = capsys.readouterr().out
    for mode in ("corrections", "corrections + active (BALD)"):
        r, end = saved[mode], np.asarray(saved[mode]["final_score"])
        assert (f"{mode:30s} at {r['labels'][-1]:5.0f} labels {r['score_mean'][-1]:5.1f} +- {r['score_std'][-1]:4.1f} % "
                f"| stream's end {end.mean():5.1f} +- {end.std():4.1f} % with {min(r['final_labels'])}-"
                f"{max(r['final_labels'])} labels") in printed
    assert saved["offline (random labels)"]["labels"][-1] > 3 * 4  # "all": every label of the 3 pool scenes
    # --replot redraws the PNG from the JSON alone; a file it did not write is refused by name.
    (out / "online_sim.png").unlink()
    assert experiment.main(["--replot", str(out / "online_sim.json")]) == saved
    assert (out / "online_sim.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (out / "other.json").write_text('{"corrections": {}}')
    with pytest.raises(SystemExit) as exit_info:
        experiment.main(["--replot", str(out / "other.json")])
    assert exit_info.value.code == 2 and not (out / "other.png").exists()
    assert f"--replot {out / 'other.json'}: expected a JSON written by this script" in capsys.readouterr().err


def test_sim_camera_reads_the_dataset_kind(sim_root, tmp_path):
    from experiments._common import load_scenes, sim_camera
    from lgps_jax.sim.camera import Camera

    assert sim_camera(load_scenes(sim_root)) == Camera()
    mixed = tmp_path / "mixed"
    shutil.copytree(sim_root, mixed)
    (mixed / "01" / "pcd0103sim.json").unlink()
    with pytest.raises(ValueError, match=r"scenes \['pcd0103'\] have no sim.json but 5 others do"):
        sim_camera(load_scenes(mixed))


def test_sim_camera_of_cornell_scenes_needs_no_mujoco(tmp_path):
    # The GPU machine has no MuJoCo: training the Cornell VAE there must not import it.
    (tmp_path / "pcd0100r.png").touch()
    code = ("import sys, types; from experiments._common import sim_camera; "
            f"scene = types.SimpleNamespace(path={str(tmp_path / 'pcd0100r.png')!r}, scene_id='pcd0100'); "
            "assert sim_camera([scene]) is None; assert 'mujoco' not in sys.modules, 'mujoco imported'")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).parents[1])
