"""The `lgps` command line: every command's success and its error paths, in-process and one subprocess smoke."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

from lgps_jax import cli, gp
from lgps_jax.candidates import CandidateConfig, cornell_background_dir, generate
from lgps_jax.label_jitter import LabelJitter
from lgps_jax.labels import read_labels
from lgps_jax.patches import PatchConfig
from lgps_jax.vae import VAEConfig, init_vae
from lgps_jax.vae_training import save_model

REPO = Path(__file__).resolve().parents[1]
TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)


def run(argv, capsys):
    code = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def vae(tmp_path_factory):
    path = tmp_path_factory.mktemp("vae") / "tiny.msgpack"
    save_model(path, init_vae(TINY)[1], TINY, PatchConfig(size=16, scale=8.0))
    return path


@pytest.fixture(scope="module")
def scene_files(cornell_root, tmp_path_factory):
    """Two Cornell scenes copied to a scratch folder (their rgb + depth)."""
    folder = tmp_path_factory.mktemp("scenes")
    for sid in ("pcd0100", "pcd0101"):
        for suffix in ("r.png", "d.tiff"):
            shutil.copy(cornell_root / "01" / f"{sid}{suffix}", folder)
    return folder


@pytest.fixture(scope="module")
def fitted(scene_files, vae, tmp_path_factory):
    """A store with labels on pcd0100 and a model fitted from it (through the CLI)."""
    folder = tmp_path_factory.mktemp("model")
    store, model = folder / "labels.jsonl", folder / "model.msgpack"
    rgb = scene_files / "pcd0100r.png"
    for i, (x, y, positive) in enumerate([(320, 250, True), (330, 240, True), (300, 200, False), (350, 280, False)]):
        assert cli.main(["label", str(store), "--scene", str(rgb), "--grasp", str(x), str(y), str(0.3 * i), "35",
                         "--positive" if positive else "--negative", "--who", "test"]) == 0
    assert cli.main(["fit", str(store), "--vae", str(vae), "--out", str(model), "--steps", "30", "--inducing", "8"]) == 0
    return store, model


def test_every_command_has_help(capsys):
    for command in ("label", "fit", "select", "candidates", "sweep", "demo"):
        with pytest.raises(SystemExit) as e:
            cli.main([command, "--help"])
        assert e.value.code == 0
        assert f"usage: lgps {command}" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        cli.main([])
    assert e.value.code == 2
    # Every option of every own command says what it does (sweep and demo hand theirs on).
    commands = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    undocumented = [f"{name} {'/'.join(action.option_strings) or action.dest}"
                    for name, parser in commands.choices.items() if parser.add_help
                    for action in parser._actions if not action.help]
    assert not undocumented


def test_label_appends_and_reports_bad_input(fitted, scene_files, tmp_path, capsys):
    store, _ = fitted
    labels = read_labels(store)
    assert [label.positive for label in labels] == [True, True, False, False]
    assert labels[2].grasp[:4] == pytest.approx((300.0, 200.0, 0.6, 35.0)) and labels[2].grasp[4] == 38.0
    assert labels[0].scene == str((scene_files / "pcd0100r.png").resolve()) and labels[0].who == "test"
    rgb = scene_files / "pcd0100r.png"
    code, _, err = run(["label", store, "--scene", rgb, "--grasp", 320, 250, 0, 35, "--negative"], capsys)
    assert code == 1 and "already labels this grasp" in err and "Traceback" not in err
    code, _, err = run(["label", store, "--scene", tmp_path / "nope.png", "--grasp", 1, 2, 0, 35, "--positive"], capsys)
    assert code == 1 and "nope.png: file not found" in err
    code, _, err = run(["label", store, "--scene", rgb, "--grasp", 700, 2, 0, 35, "--positive"], capsys)
    assert code == 1 and "outside the 640x480 image" in err
    code, _, err = run(["label", store, "--scene", rgb, "--grasp", 1, 2, 0, "--positive"], capsys)
    assert code == 1 and "expected 4 or 5 numbers" in err
    code, _, err = run(["label", store, "--scene", rgb, "--grasp", "nan", 2, 0, 35, "--positive"], capsys)
    assert code == 1 and "expected 5 finite numbers" in err
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{oops\n")
    code, _, err = run(["label", bad, "--scene", rgb, "--grasp", 1, 2, 0, 35, "--positive"], capsys)
    assert code == 1 and "line 1: not valid JSON" in err
    assert len(read_labels(store)) == 4


def test_fit_writes_a_loadable_model(fitted, vae):
    _, model_path = fitted
    model, meta = cli.load_model(model_path)
    assert meta["positives"] == 2 and meta["negatives"] == 2 and meta["scenes"] == 1
    assert meta["vae"] == str(Path(vae).resolve())
    # Each of the 4 labels trains with its copies: LabelJitter's default, recorded with the model.
    per_label = LabelJitter(**meta["label_jitter"]).codes_per_label
    assert per_label == LabelJitter().codes_per_label == 10
    assert meta["n_codes"] == 4 * per_label and model.opening.codes.shape == (8, TINY.latent_dim)  # --inducing 8
    # The opening regressor was fitted on the two positives (35 px each): it predicts their opening.
    assert float(np.exp(model.opening.log_mean)) == pytest.approx(35.0, rel=1e-5)
    # The selection rule it was fitted with comes back with it.
    assert model.gp_config.selection == meta["gp_config"]["selection"] == "lcb"
    assert model.gp_config.num_inducing == 8


def test_fit_defaults_to_the_committed_vae_as_load_encoder_does(fitted, vae, tmp_path, monkeypatch):
    # Without --vae, `lgps fit` uses lgps_jax.select.DEFAULT_VAE (pointed at the tiny VAE here, to keep
    # the test cheap) and records that path, so `lgps select` finds the same encoder.
    import lgps_jax.select

    monkeypatch.setattr(lgps_jax.select, "DEFAULT_VAE", Path(vae))
    store, model_path = fitted
    out = tmp_path / "default.msgpack"
    assert cli.main(["fit", str(store), "--out", str(out), "--steps", "30", "--inducing", "8"]) == 0
    (model, meta), (reference, _) = cli.load_model(out), cli.load_model(model_path)
    assert meta["vae"] == str(Path(vae).resolve())
    np.testing.assert_array_equal(model.opening.codes, reference.opening.codes)


def test_fit_trains_on_implicit_negatives_by_default_and_records_them(fitted, vae, tmp_path, capsys):
    store, model_path = fitted
    out = tmp_path / "plain.msgpack"
    args = ["fit", store, "--vae", vae, "--out", out, "--steps", 30, "--inducing", 8]
    code, _, err = run(args + ["--implicit-negatives", 0], capsys)
    assert code == 0, err
    (model, meta), (plain, plain_meta) = cli.load_model(model_path), cli.load_model(out)
    assert meta["implicit_negatives"] == {"per_positive": 10, "min_distance": 20.0, "min_positives": 2, "seed": 0}
    assert plain_meta["implicit_negatives"] is None
    # The scene's two positives pass over some of its candidates: the classifier changes, the
    # opening regressor (positives only) does not.
    np.testing.assert_array_equal(model.opening.codes, plain.opening.codes)
    assert float(model.opening.log_mean) == float(plain.opening.log_mean)
    probe = plain.opening.codes
    assert np.abs(np.asarray(gp.predict(model.classifier, probe)[0] - gp.predict(plain.classifier, probe)[0])).max() > 1e-3
    code, _, err = run(args + ["--backgrounds", tmp_path / "nowhere"], capsys)
    assert code == 1 and "nowhere: folder not found" in err and "Traceback" not in err
    # A scene with one positive label brings none, and its candidates are never made.
    one = tmp_path / "one.jsonl"
    one.write_text(store.read_text().splitlines(True)[0] + store.read_text().splitlines(True)[2])
    code, _, err = run(["fit", one, "--vae", vae, "--out", tmp_path / "one.msgpack", "--steps", 30, "--inducing", 8,
                        "--backgrounds", tmp_path / "nowhere"], capsys)
    assert code == 0, err


def test_fit_on_negatives_alone_says_select_will_choose_at_random(fitted, scene_files, vae, tmp_path, capsys):
    store = tmp_path / "negatives.jsonl"
    for i, (x, y) in enumerate([(300, 200), (350, 280)]):
        assert cli.main(["label", str(store), "--scene", str(scene_files / "pcd0100r.png"), "--grasp", str(x), str(y),
                         str(0.3 * i), "35", "--negative"]) == 0
    out = tmp_path / "negatives.msgpack"
    code, stdout, err = run(["fit", store, "--vae", vae, "--out", out, "--steps", 30, "--inducing", 8], capsys)
    assert code == 0 and "(0 positive)" in stdout
    assert "no positive label: `lgps select` chooses a random candidate" in err
    assert int(cli.load_model(out)[0].classifier.positives) == 0
    rgb, depth = scene_files / "pcd0101r.png", scene_files / "pcd0101d.tiff"
    code, stdout, err = run(["select", rgb, depth, "--model", out, "--json", "--out", tmp_path / "n.png"], capsys)
    assert code == 0 and json.loads(stdout)["chosen_by"] == "random", err
    code, stdout, _ = run(["select", rgb, depth, "--model", out, "--out", tmp_path / "n.png"], capsys)
    assert "at random: the model has no positive label" in stdout
    # The fixture's model: 2 positive labels, each trained with its copies.
    assert int(cli.load_model(fitted[1])[0].classifier.positives) == 2 * LabelJitter().codes_per_label


def test_fit_errors(fitted, vae, tmp_path, capsys):
    store, _ = fitted
    out = tmp_path / "m.msgpack"
    code, _, err = run(["fit", tmp_path / "none.jsonl", "--vae", vae, "--out", out], capsys)
    assert code == 1 and "does not exist" in err
    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    code, _, err = run(["fit", empty, "--vae", vae, "--out", out], capsys)
    assert code == 1 and "is empty" in err
    code, _, err = run(["fit", store, "--vae", tmp_path / "no_vae.msgpack", "--out", out], capsys)
    assert code == 1 and "no_vae.msgpack does not exist" in err
    corrupt = tmp_path / "corrupt.msgpack"
    corrupt.write_bytes(b"\x00garbage")
    code, _, err = run(["fit", store, "--vae", corrupt, "--out", out], capsys)
    assert code == 1 and "corrupt" in err
    assert not out.exists() and "Traceback" not in err
    (tmp_path / "file").write_text("in the way")
    code, _, err = run(["fit", store, "--vae", vae, "--out", tmp_path / "file" / "m.msgpack"], capsys)
    assert code == 1 and f"output folder {tmp_path / 'file'} cannot be written" in err  # checked before the fit


def test_select_prints_json_and_draws(fitted, scene_files, tmp_path, capsys):
    _, model = fitted
    png = tmp_path / "sel.png"
    code, out, err = run(["select", scene_files / "pcd0101r.png", scene_files / "pcd0101d.tiff", "--model", model,
                          "--json", "--out", png], capsys)
    assert code == 0, err
    result = json.loads(out)
    assert result["height"] == 38.0 and 0 <= result["score"] <= 1 and result["figure"] == str(png)
    assert 0 <= result["x"] < 640 and 0 <= result["y"] < 480 and -np.pi / 2 <= result["theta"] < np.pi / 2
    assert result["opening"] == pytest.approx(35.0, abs=1.0)  # the positives' opening
    assert png.stat().st_size > 10_000
    assert result["backgrounds"] is None  # a scratch folder, no Cornell layout around it: no MOG2 cue
    assert result["chosen_by"] == "lcb"  # the model has positives: the default rule
    code, out, _ = run(["select", scene_files / "pcd0101r.png", scene_files / "pcd0101d.tiff", "--model", model,
                        "--out", png], capsys)
    assert code == 0 and out.startswith("grasp x=") and "MOG2" not in out and ", by lcb)" in out


def test_select_finds_the_empty_table_images_of_a_cornell_folder(fitted, cornell_root, tmp_path, capsys):
    # A scene of a Cornell-layout folder gets ROOT/backgrounds, the MOG2 cue the experiments' candidates
    # were made with, as `lgps candidates` and the README's Python example do; --backgrounds still wins.
    _, model = fitted
    rgb, depth = cornell_root / "01" / "pcd0101r.png", cornell_root / "01" / "pcd0101d.tiff"
    bg = cornell_background_dir(cornell_root)
    code, out, err = run(["select", rgb, depth, "--model", model, "--json", "--out", tmp_path / "a.png"], capsys)
    assert code == 0, err
    found = json.loads(out)
    assert Path(found["backgrounds"]) == bg.resolve()
    explicit = tmp_path / "bg"
    shutil.copytree(bg, explicit)
    code, out, err = run(["select", rgb, depth, "--model", model, "--json", "--out", tmp_path / "b.png",
                          "--backgrounds", explicit], capsys)
    assert code == 0, err
    given = json.loads(out)
    assert given["backgrounds"] == str(explicit)
    # Same images, so the same candidates up to OpenCV's GrabCut noise (RESULTS.md, Notes).
    assert abs(found["n_candidates"] - given["n_candidates"]) <= max(2, given["n_candidates"] // 50)
    code, out, _ = run(["select", rgb, depth, "--model", model, "--out", tmp_path / "c.png"], capsys)
    assert code == 0 and f"MOG2 cue from {bg.resolve()}" in out


def test_select_errors(fitted, scene_files, tmp_path, capsys):
    _, model = fitted
    rgb, depth = scene_files / "pcd0101r.png", scene_files / "pcd0101d.tiff"
    d = tifffile.imread(depth)
    nan = tmp_path / "nan.tiff"
    d_nan = d.copy()
    d_nan[10, 20] = np.nan
    tifffile.imwrite(nan, d_nan)
    small = tmp_path / "small.tiff"
    tifffile.imwrite(small, d[:240, :320])
    zeros = tmp_path / "zeros.tiff"
    tifffile.imwrite(zeros, np.zeros_like(d))
    blank, flat = tmp_path / "blank.png", tmp_path / "flat.tiff"  # an empty grey table: nothing to grasp
    cv2.imwrite(str(blank), np.full((*d.shape, 3), 128, np.uint8))
    tifffile.imwrite(flat, np.ones_like(d))
    cases = [([rgb, nan], "non-finite values"), ([rgb, zeros], f"and {d.size} at or below 0"),
             ([rgb, small], "expected the same size"), ([blank, flat], f"{blank}: no object found"),
             ([tmp_path / "none.png", depth], "file not found"), ([depth, depth], "expected uint8 of shape (H, W, 3)")]
    for files, message in cases:
        code, _, err = run(["select", *files, "--model", model, "--out", tmp_path / "x.png"], capsys)
        assert code == 1 and message in err and "Traceback" not in err, (files, err)
    # The hole the strict reader refused is inpainted on request, and the choice is made as usual.
    code, out, err = run(["select", rgb, nan, "--model", model, "--json", "--fill-depth-holes",
                          "--out", tmp_path / "x.png"], capsys)
    assert code == 0 and 0 <= json.loads(out)["score"] <= 1, err
    code, _, err = run(["select", rgb, depth, "--model", tmp_path / "none.msgpack"], capsys)
    assert code == 1 and "does not exist" in err
    (tmp_path / "file").write_text("in the way")
    code, _, err = run(["select", rgb, depth, "--model", model, "--out", tmp_path / "file" / "x.png"], capsys)
    assert code == 1 and f"output folder {tmp_path / 'file'} cannot be written" in err
    code, _, err = run(["select", rgb, depth, "--model", model, "--backgrounds", tmp_path / "nobg"], capsys)
    assert code == 1 and "--backgrounds" in err
    # A VAE of another latent size than the model's codes is refused before anything is encoded.
    wider = dataclasses.replace(TINY, latent_dim=TINY.latent_dim + 2)
    other = tmp_path / "wider.msgpack"
    save_model(other, init_vae(wider)[1], wider, PatchConfig(size=16, scale=8.0))
    code, _, err = run(["select", rgb, depth, "--model", model, "--vae", other], capsys)
    assert code == 1 and f"fitted on {TINY.latent_dim}-dimensional codes" in err
    assert f"encodes {wider.latent_dim}" in err
    assert "Traceback" not in err
    # A model file of an older lgps_jax (its classifier without the count of positives) is refused, with the remedy.
    from flax import serialization

    payload = serialization.msgpack_restore(model.read_bytes())
    del payload["tree"]["['classifier'].positives"]
    older = tmp_path / "older.msgpack"
    older.write_bytes(serialization.msgpack_serialize(payload))
    code, _, err = run(["select", rgb, depth, "--model", older], capsys)
    assert code == 1 and "missing [\"['classifier'].positives\"]" in err and "fit the model again with `lgps fit`" in err
    assert "Traceback" not in err


def test_candidates_draws_the_generator_output(cornell_root, tmp_path, capsys):
    png = tmp_path / "c.png"
    code, out, err = run(["candidates", "--root", cornell_root, "--scene", "pcd0100", "--out", png, "--patches", 4,
                          "--patch-size", 32], capsys)
    assert code == 0, err
    bg = cornell_background_dir(cornell_root)
    import warnings

    from lgps_jax.data import load_cornell
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = load_cornell(cornell_root, scene_ids=["pcd0100"])[0]
    n = len(generate(scene.rgb, scene.depth, CandidateConfig(background_dir=str(bg)), seed=0))
    # The generator's count can differ by a candidate or two between runs (OpenCV's MOG2/GrabCut threads).
    reported = int(out.split(":")[1].split()[0])
    assert abs(reported - n) <= max(2, n // 50) and n > 20, (reported, n)
    assert "4 patches of 32 px" in out and png.stat().st_size > 10_000
    code, _, err = run(["candidates", "--root", cornell_root, "--scene", "pcd9999"], capsys)
    assert code == 1 and "pcd9999" in err and "not found" in err
    code, _, err = run(["candidates", "--rgb", cornell_root / "01" / "pcd0100r.png"], capsys)
    assert code == 1 and "--rgb and --depth go together" in err
    code, _, err = run(["candidates", "--root", tmp_path / "nowhere"], capsys)
    assert code == 1 and "folder not found" in err
    blank, flat = tmp_path / "blank.png", tmp_path / "flat.tiff"  # an empty grey table: nothing to grasp
    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    tifffile.imwrite(flat, np.ones((480, 640), np.float32))
    code, _, err = run(["candidates", "--rgb", blank, "--depth", flat, "--out", png], capsys)
    assert code == 1 and f"{blank}: no object found" in err and "Traceback" not in err


def _tiny_problem_file(path):
    from lgps_jax.sweep import ALL, SweepProblem, save_problem

    rng = np.random.default_rng(0)
    s, c, d, r, t = 6, 5, 3, 2, 2
    codes = rng.normal(size=(s, c, d)).astype(np.float32)
    poses = np.zeros((s, c, 3), np.float32)
    poses[..., 0], poses[..., 1] = 40 + 50 * np.arange(c), 100
    positives = np.c_[poses[:, 0], np.full((s, 1), 40.0), np.full((s, 1), 38.0)][:, None].astype(np.float32)
    label_codes = np.concatenate([codes[:, 0], codes[:, 1]])
    problem = SweepProblem(
        budgets=np.array([0, 4, ALL]), label_codes=label_codes, label_y=np.r_[np.ones(s), np.zeros(s)].astype(np.float32),
        label_openings=np.full(2 * s, 40.0, np.float32), label_scene=np.r_[np.arange(s), np.arange(s)],
        label_index=np.tile(np.arange(8), (3, r, 1)), label_mask=np.arange(8)[None, None] < np.array([0, 4, 8])[:, None, None]
        * np.ones((1, r, 1), int), budget_size=np.array([[0, 0], [4, 4], [8, 8]]),
        test_scenes=np.array([[4, 5], [4, 5]])[:, :t], cand_codes=codes, cand_poses=poses, cand_mask=np.ones((s, c), bool),
        positives=positives, positives_mask=np.ones((s, 1), bool))
    save_problem(problem, path)


def test_sweep_runs_the_experiment_script(tmp_path, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO))
    problem = tmp_path / "p.npz"
    _tiny_problem_file(problem)
    code, out, err = run(["sweep", "--", "--problem", problem, "--out", tmp_path, "--tag", "t", "--gp-steps", 20,
                          "--inducing", 8, "--loop", "none", "--replicates", 2, "--size-groups", 1], capsys)
    assert code == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert set(summary) == {"LGPS", "Ours-LR", "random"} and set(summary["LGPS"]) == {"0", "4", "all"}
    saved = json.loads((tmp_path / "t_sweep.json").read_text())
    assert saved["LGPS"]["all"]["mean"] == pytest.approx(summary["LGPS"]["all"], abs=0.05)
    code, _, err = run(["sweep", "--", "--problem", tmp_path / "none.npz"], capsys)
    assert code == 1 and "none.npz" in err and "Traceback" not in err


def test_demo_is_dispatched_or_reported(capsys, monkeypatch):
    if importlib.util.find_spec("lgps_jax.demo") is None:
        code, _, err = run(["demo"], capsys)
        assert code == 2 and "lgps_jax.demo is missing" in err
    else:
        import lgps_jax.demo

        seen = []
        monkeypatch.setattr(lgps_jax.demo, "main", lambda argv: seen.append(argv) or {})
        assert run(["demo", "--", "--tiny"], capsys)[0] == 0
        assert run(["demo", "--views", 3, "--tiny"], capsys)[0] == 0  # options straight after the command
        assert seen == [["--tiny"], ["--views", "3", "--tiny"]]
    with pytest.raises(SystemExit) as e:  # only demo and sweep pass arguments on
        cli.main(["candidates", "--bogus"])
    assert e.value.code == 2 and "unrecognized arguments: --bogus" in capsys.readouterr().err


def test_console_script_smoke(tmp_path):
    exe = shutil.which("lgps") or None
    base = [exe] if exe else [sys.executable, "-m", "lgps_jax.cli"]
    done = subprocess.run([*base, "label", str(tmp_path / "s.jsonl"), "--scene", str(tmp_path / "none.png"),
                           "--grasp", "1", "2", "0", "30", "--positive"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "lgps label: error:" in done.stderr and "Traceback" not in done.stderr
    assert subprocess.run([*base, "--help"], capture_output=True, text=True, timeout=120).returncode == 0
