"""Flow-policy training: samples per variant, a tiny run, its checkpoint, resuming, the CLI."""

import json
import shutil
from dataclasses import replace as dc_replace

import numpy as np
import pytest
import torch

from flow_dataset import BASE, SIP, open_reader, write_dataset
from give_drake import train as train_cli
from give_drake.common.weights_manifest import file_digest
from give_drake.policy.flow.checkpoint import load_policy
from give_drake.policy.flow.configuration_flow import FlowPolicyConfig
from give_drake.policy.flow.processor_flow import WordVocabulary
from give_drake.common.hand_types import GESTURES
from give_drake.common.dataset_keys import ACTION, RAY_FIXED_K
from give_drake.prompt.vgp import VgpConfig
from give_drake.training.flow_data import (FlowDataError, chunk_windows, cue_aligned_chunks,
                                           semantic_cue_chunks, recorded_marks, mark_cue_chunks,
                                           episode_texts, load_samples, split_episodes)
from give_drake.training.train_flow import (TrainError, TrainOptions, Trainer, color_jitter,
                                            jitter_matrices, random_shift, train)
from planning.action_chunk import ActionChunk

TINY = FlowPolicyConfig(head_size=(24, 32), wrist_size=(12, 16), head_widths=(8, 16),
                        wrist_widths=(8,), context_dim=32, head_hidden=64, head_blocks=2,
                        time_dim=16, text_dim=8, max_words=24, horizon=4, euler_steps=5)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("flow") / "ds")


@pytest.fixture(scope="module")
def run(dataset, tmp_path_factory):
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("run") / "give"
    opts = TrainOptions(dataset=dataset, out=out, variant="give", steps=200, batch_size=16,
                        lr=2e-3, warmup=20, val_every=100, log_every=50, checkpoint_every=100,
                        quiet=True)
    return opts, train(opts, open_reader(dataset), TINY)


def test_chunks_hold_the_last_action():
    actions = np.arange(5.0)[:, None] * np.ones((1, 2))
    windows = chunk_windows(actions, 3)
    assert windows.shape == (5, 3, 2)
    np.testing.assert_array_equal(windows[0, :, 0], [0, 1, 2])
    np.testing.assert_array_equal(windows[4, :, 0], [4, 4, 4])


def test_cue_aligned_chunks_start_where_the_cue_is_visible():
    actions = np.maximum(np.arange(16.0) - 9.0, 0.0)[:, None] * np.ones((1, 2))  # holds to 9
    pointing, other = GESTURES.index("pointing"), GESTURES.index("other")
    gestures = np.array([other] * 7 + [pointing] * 9)
    chunks = chunk_windows(actions, 4)
    aligned = cue_aligned_chunks(chunks, actions, gestures, lead_frames=3)
    for k in (7, 8):                          # held, the cue visible from 7 to the start
        np.testing.assert_array_equal(aligned[k], chunks[9])
    for k in [*range(7), *range(9, 16)]:      # before the cue, the start, the motion
        np.testing.assert_array_equal(aligned[k], chunks[k])
    assert not np.array_equal(chunks[8], chunks[9])
    np.testing.assert_array_equal(cue_aligned_chunks(chunks, actions, gestures, 0), chunks)
    everything_other = np.full(16, other)     # a start no gesture cued keeps its wait
    np.testing.assert_array_equal(cue_aligned_chunks(chunks, actions, everything_other, 3),
                                  chunks)
    lead_one = cue_aligned_chunks(chunks, actions, gestures, 1)
    np.testing.assert_array_equal(lead_one[8], chunks[9])
    np.testing.assert_array_equal(lead_one[7], chunks[7])


def test_a_late_start_is_labelled_from_the_sip_arrival():
    ramp = np.maximum(np.arange(24.0) - 11.0, 0.0)                 # holds to 11, then moves
    actions = np.minimum(ramp, 4.0)[:, None] * np.ones((1, 2))     # holds 15-18 (carrying) ...
    actions[19:] += np.arange(1.0, 6.0)[:, None]                    # ... and moves again at 18
    base, sip = "pick it", "pick it. Gesture: pointing"
    texts = [base] * 5 + [sip] * 19                                 # the SIP arrives at 5
    chunks = chunk_windows(actions, 4)
    late = semantic_cue_chunks(chunks, actions, texts, base)
    for k in range(5, 11):                    # home, the SIP read: the first start's chunk
        np.testing.assert_array_equal(late[k], chunks[11])
    for k in [*range(5), *range(11, 24)]:     # before the SIP, the start, the later hold
        np.testing.assert_array_equal(late[k], chunks[k])
    assert not np.array_equal(chunks[10], chunks[11])
    assert not np.array_equal(chunks[16], chunks[18])
    on_time = semantic_cue_chunks(chunks, actions, [base] * 12 + [sip] * 12, base)
    np.testing.assert_array_equal(on_time, chunks)   # started before the SIP came: kept


def test_a_late_start_is_labelled_from_the_end_of_the_pointing_while_the_mark_shows():
    actions = np.minimum(np.maximum(np.arange(24.0) - 14.0, 0.0), 4.0)[:, None] * np.ones((1, 2))
    pointing, none = GESTURES.index("pointing"), GESTURES.index("none")
    gestures = np.array([none] * 3 + [pointing] * 6 + [none] * 15)   # points 3-8, starts at 14
    marked = np.array([False] * 5 + [True] * 19)
    chunks = chunk_windows(actions, 4)
    late = mark_cue_chunks(chunks, actions, gestures, marked)
    for k in range(9, 14):                   # hand down, ring shown, arm home: go
        np.testing.assert_array_equal(late[k], chunks[14])
    for k in [*range(9), *range(14, 24)]:    # the pointing itself keeps its labels
        np.testing.assert_array_equal(late[k], chunks[k])
    unmarked = mark_cue_chunks(chunks, actions, gestures, np.zeros(24, bool))
    np.testing.assert_array_equal(unmarked, chunks)
    on_cue = mark_cue_chunks(chunks, actions, np.full(24, pointing), marked)
    np.testing.assert_array_equal(on_cue, chunks)    # started while pointing: cue_aligned's


def test_training_with_a_cue_lead_learns_the_start_early(tmp_path):
    held = write_dataset(tmp_path / "held", hold=5)        # a_0 = ... = a_5, then moving
    reader = open_reader(held)
    opts = TrainOptions(dataset=held, out=tmp_path / "cue", cue_lead=0.3, val_fraction=0.0,
                        quiet=True)
    chunks = Trainer(opts, reader, TINY).train_data.chunks[:20]
    plain = Trainer(TrainOptions(dataset=held, out=tmp_path / "plain", val_fraction=0.0,
                                 quiet=True), reader, TINY).train_data.chunks[:20]
    for k in (2, 3, 4):                                    # 3 frames (0.3 s at 10 fps) ahead
        np.testing.assert_array_equal(chunks[k], plain[5])
    np.testing.assert_array_equal(chunks[1], plain[1])
    assert not np.array_equal(plain[4], plain[5])
    baseline = TrainOptions(dataset=write_dataset(tmp_path / "old", hand=False), cue_lead=0.3,
                            out=tmp_path / "b", variant="baseline", quiet=True)
    with pytest.raises(FlowDataError, match="hand.gesture needed for overlay 'none' and cue"):
        Trainer(baseline, open_reader(baseline.dataset), TINY)


def test_split_holds_out_episodes():
    assert split_episodes(2, 0.1) == ([0], [1])
    train_eps, held = split_episodes(20, 0.1)
    assert held == [9, 19] and len(train_eps) == 18
    assert split_episodes(1, 0.1) == ([0], [])


def test_variants_differ_only_in_their_inputs(dataset):
    reader = open_reader(dataset)
    assert episode_texts(reader, 0, "base") == [BASE] * 20
    assert episode_texts(reader, 0, "sip")[9:11] == [BASE, SIP]
    vocab = WordVocabulary.build([BASE, SIP])
    heads, tokens = {}, {}
    for variant in ("baseline", "vgp_keypoints", "vgp_ray", "give", "give_adaptive"):
        config = FlowPolicyConfig(variant=variant, head_size=(48, 64), horizon=4)
        samples = load_samples(reader, [0], config, vocab)
        assert samples.head.shape == (20, 48, 64, 3) and samples.chunks.shape == (20, 4, 10)
        heads[variant], tokens[variant] = samples.head.astype(int), samples.tokens
    skeleton = np.abs(heads["vgp_keypoints"] - heads["baseline"]).max(-1) > 60
    ray = np.abs(heads["vgp_ray"] - heads["vgp_keypoints"]).max(-1) > 60
    assert skeleton.any() and ray.any()
    np.testing.assert_array_equal(heads["give"], heads["vgp_ray"])        # same image...
    assert not np.array_equal(tokens["give"], tokens["vgp_ray"])           # ...other text
    assert not np.array_equal(heads["give_adaptive"], heads["give"])       # the other ray


def test_a_dataset_without_hand_records_trains_only_the_baseline(tmp_path):
    reader = open_reader(write_dataset(tmp_path / "old", episodes=1, frames=4, hand=False))
    vocab = WordVocabulary.build([BASE])
    baseline = load_samples(reader, [0], FlowPolicyConfig(variant="baseline", horizon=4), vocab)
    assert len(baseline) == 4
    with pytest.raises(FlowDataError, match="hand.keypoints_px"):
        load_samples(reader, [0], FlowPolicyConfig(variant="give"), vocab)


def test_jitter_matrices_turn_hue_about_grey_and_scale_saturation_and_brightness():
    third = torch.tensor([2.0 * np.pi / 3.0])
    turn = jitter_matrices(third, torch.ones(1), torch.ones(1))[0]
    assert torch.allclose(turn @ torch.tensor([1.0, 0.0, 0.0]), torch.tensor([0.0, 1.0, 0.0]),
                          atol=1e-6)
    grey = torch.tensor([0.4, 0.4, 0.4])
    for angle, sat, bright in ((1.0, 1.0, 1.0), (2.5, 0.3, 1.0), (-1.0, 1.7, 1.0)):
        m = jitter_matrices(torch.tensor([angle]), torch.tensor([sat]), torch.tensor([bright]))[0]
        assert torch.allclose(m @ grey, grey, atol=1e-6)
    flat = jitter_matrices(torch.zeros(1), torch.zeros(1), torch.full((1,), 0.5))[0]
    assert torch.allclose(flat @ torch.tensor([0.9, 0.3, 0.0]), torch.full((3,), 0.2), atol=1e-6)


def test_color_jitter_recolours_the_scene_and_keeps_the_overlay():
    images = torch.zeros((8, 6, 6, 3), dtype=torch.uint8)
    images[..., 2] = 200                                       # a blue sleeve
    keep = torch.zeros((8, 6, 6), dtype=torch.bool)
    keep[:, 2, :] = True                                       # the drawn ray
    images[:, 2, :] = torch.tensor([255, 0, 255], dtype=torch.uint8)
    out = color_jitter(images, keep, 1.0, torch.Generator().manual_seed(0))
    assert torch.equal(out[:, 2], images[:, 2])
    changed = (out[:, 0, 0].int() - images[:, 0, 0].int()).abs().sum(dim=1)
    assert (changed > 30).sum() >= 6                           # most images recoloured
    assert torch.equal(color_jitter(images, keep, 0.0, torch.Generator()), images)


def test_a_jittered_training_step_runs_and_validation_is_not_jittered(dataset, tmp_path):
    opts = TrainOptions(dataset=dataset, out=tmp_path / "cj", color_jitter=1.0, batch_size=4,
                        quiet=True)
    trainer = Trainer(opts, open_reader(dataset), TINY)
    assert np.isfinite(trainer.train_step())
    first = trainer.validation_loss()
    assert first == trainer.validation_loss()                  # fixed noise, no jitter


def test_samples_mark_the_overlay_pixels_the_variant_drew(dataset):
    reader = open_reader(dataset)
    vocab = WordVocabulary.build([BASE, SIP])
    give = load_samples(reader, [0], dc_replace(TINY, variant="give"), vocab)
    baseline = load_samples(reader, [0], dc_replace(TINY, variant="baseline"), vocab)
    assert give.overlay.shape == give.head.shape[:3] and give.overlay.any()
    assert not baseline.overlay.any()
    assert "overlay" in give.batch(np.array([0, 1]))


def test_the_target_mark_is_drawn_from_the_third_ray_on(dataset):
    reader = open_reader(dataset)
    vocab = WordVocabulary.build([BASE, SIP])
    config = FlowPolicyConfig(variant="give", head_size=(48, 64), horizon=4)
    plain = load_samples(reader, [0], config, vocab).head
    marked = load_samples(reader, [0], dc_replace(config, target_mark_hold_s=30.0), vocab).head
    differs = [not np.array_equal(a, b) for a, b in zip(plain, marked)]
    assert differs == [False, False] + [True] * 18       # every frame has a ray here
    keypoints = load_samples(reader, [0], dc_replace(config, variant="vgp_keypoints",
                                                     target_mark_hold_s=30.0), vocab).head
    np.testing.assert_array_equal(keypoints, load_samples(
        reader, [0], dc_replace(config, variant="vgp_keypoints"), vocab).head)   # no ray, no mark


def test_recorded_marks_outlive_the_rays():
    rays = np.array([[100.0, 50.0, 1.0]] * 5 + [[0.0, 0.0, 0.0]] * 30)
    arrays = {RAY_FIXED_K: rays, ACTION: np.zeros((35, 10))}
    marks = recorded_marks(arrays, "ray", VgpConfig(target_mark_hold_s=2.0), fps=10.0)
    assert [m is not None for m in marks] == [False] * 2 + [True] * 23 + [False] * 10
    np.testing.assert_allclose(marks[20], [100.0, 50.0])
    assert all(m is None for m in recorded_marks(arrays, "ray", VgpConfig(), fps=10.0))
    assert all(m is None for m in recorded_marks(arrays, "keypoints",
                                                 VgpConfig(target_mark_hold_s=2.0), fps=10.0))


def test_random_shift_moves_whole_images():
    g = torch.Generator().manual_seed(0)
    images = torch.zeros(8, 10, 12, 3, dtype=torch.uint8)
    images[:, 5, 6] = 200
    shifted = random_shift(images, 2, g)
    assert shifted.shape == images.shape
    assert (shifted.reshape(8, -1).max(1).values == 200).all()
    assert not torch.equal(shifted, images)


def test_tiny_run_writes_a_loadable_checkpoint(run):
    opts, summary = run
    out = opts.out
    for name in ("checkpoint.pt", "policy.pt", "policy_fp16.pt", "curve.png", "train.json"):
        assert (out / name).is_file(), name
    listed = json.loads((out / "weights_manifest.json").read_text())["files"]
    assert sorted(listed) == ["policy.pt", "policy_fp16.pt"]
    assert listed["policy_fp16.pt"] == file_digest(out / "policy_fp16.pt")
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [row["step"] for row in log] == [50, 100, 150, 200]
    assert [row["val_loss"] is not None for row in log] == [False, True, False, True]
    assert all(np.isfinite(row["val_loss"]) for row in log if row["val_loss"] is not None)
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert summary["dataset"] == {"episodes": 2, "frames": 40, "train_episodes": [0],
                                  "val_episodes": [1], "train_frames": 20,
                                  "parts": [{"dataset": str(opts.dataset.resolve()),
                                             "episodes": 2, "frames": 40}]}
    model, vocab, payload = load_policy(out / "policy_fp16.pt")
    assert payload["base_instruction"] == BASE and payload["config"]["variant"] == "give"
    batch = {"head": torch.zeros(1, 24, 32, 3, dtype=torch.uint8),
             "wrist": torch.zeros(1, 12, 16, 3, dtype=torch.uint8),
             "tokens": torch.from_numpy(vocab.encode(SIP, 24))[None],
             "state": torch.zeros(1, 14)}
    chunk = model.sample(batch)[0].numpy()
    ActionChunk.from_array(chunk, 0.0, 0.1).validate()
    assert abs(chunk[0, 2] - 0.9) < 0.2             # z of every demonstration is 0.9


def test_resume_continues_and_refuses_other_options(run, dataset):
    opts, _ = run
    longer = TrainOptions(**{**opts.__dict__, "steps": 220})
    summary = train(longer, open_reader(dataset), TINY)
    assert summary["steps"] == 220
    log = (opts.out / "log.jsonl").read_text().splitlines()
    assert [json.loads(line)["step"] for line in log] == [50, 100, 150, 200, 220]
    with pytest.raises(TrainError, match="variant"):
        train(TrainOptions(**{**opts.__dict__, "variant": "baseline"}), open_reader(dataset), TINY)


@pytest.mark.parametrize("args, named", [
    (["--steps", "0"], "--steps"),
    (["--set", "colour=1"], "--set colour=1"),
    (["--set", "horizon=x"], "not JSON"),
    (["--device", "tpu"], "--device"),
    (["--state-noise", "-1"], "--state-noise"),
    (["--cue-lead", "-1"], "--cue-lead"),
    (["--color-jitter", "1.5"], "--color-jitter"),
])
def test_bad_arguments_exit_2_with_one_line(dataset, tmp_path, capsys, args, named):
    rc = train_cli.main(["--dataset", str(dataset), "--out", str(tmp_path / "o"), "--quiet", *args])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and named in err


def test_two_datasets_train_end_to_end_and_resume_only_with_both(dataset, tmp_path, capsys):
    far = write_dataset(tmp_path / "far", episodes=2, frames=10)
    out = tmp_path / "both"
    tiny = ["--set", "head_size=[24,32]", "--set", "wrist_size=[12,16]",
            "--set", "head_widths=[8,16]", "--set", "wrist_widths=[8]", "--set", "context_dim=32",
            "--set", "head_hidden=64", "--set", "head_blocks=2", "--set", "horizon=4"]
    common = ["--out", str(out), "--batch-size", "4", "--val-every", "5", "--quiet", *tiny]
    assert train_cli.main(["--dataset", str(dataset), str(far), "--steps", "5", *common]) == 0
    summary = json.loads((out / "train.json").read_text())
    assert summary["dataset"]["episodes"] == 4 and summary["dataset"]["frames"] == 60
    assert [p["dataset"] for p in summary["dataset"]["parts"]] == [str(dataset.resolve()),
                                                                   str(far.resolve())]
    assert summary["options"]["dataset"] == [str(dataset), str(far)]
    assert train_cli.main(["--dataset", str(dataset), str(far), "--steps", "7", *common]) == 0
    assert json.loads((out / "train.json").read_text())["steps"] == 7
    capsys.readouterr()
    assert train_cli.main(["--dataset", str(dataset), "--steps", "9", *common]) == 2
    assert "dataset" in capsys.readouterr().err


def test_missing_dataset_exits_2(tmp_path, capsys):
    assert train_cli.main(["--dataset", str(tmp_path / "none"), "--out", str(tmp_path / "o")]) == 2
    assert "--dataset" in capsys.readouterr().err


def test_the_trained_checkpoint_drives_the_policy_system(run):
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.parsing import Parser
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.sensors import ImageRgba8U

    from give_drake.common.paths import DEFAULT_SCENARIO, MODELS_DIR
    from give_drake.policy.config import PolicyConfig
    from give_drake.policy.flow.config import FlowBackendConfig
    from give_drake.policy.policy_system import PolicySystem
    from give_drake.scenario import load_scenario

    opts, _ = run
    scenario = load_scenario(DEFAULT_SCENARIO)
    scenario.vgp.mode = "ray"         # the 'give' variant's overlay (the default is depth_adaptive)
    plant = MultibodyPlant(0.0)
    for fruit in ("peach", "mango", "carrot"):
        Parser(plant).AddModels(str(MODELS_DIR / f"{fruit}.sdf"))
    plant.Finalize()
    config = PolicyConfig(backend="flow",
                          flow=FlowBackendConfig(checkpoint=str(opts.out / "policy_fp16.pt")))
    system = PolicySystem(plant, scenario, config)
    context = system.CreateDefaultContext()
    system.GetInputPort("arm_state").FixValue(context, np.zeros(12))
    system.GetInputPort("robot_state").FixValue(context, np.zeros(14))
    system.GetInputPort("instruction").FixValue(context, SIP)
    for port, (w, h) in (("augmented_image", (640, 480)), ("wrist_image", (320, 240))):
        image = ImageRgba8U(w, h)
        image.mutable_data[...] = 50
        system.GetInputPort(port).FixValue(context, image)
    Simulator(system, context).AdvanceTo(0.6)
    assert system.GetOutputPort("policy_error").Eval(context)[0] == 0.0
    chunk = system.GetOutputPort("action_chunk").Eval(context)
    assert chunk.validation_error() is None and chunk.horizon == TINY.horizon


def test_the_default_token_budget_holds_every_rules_sip_instruction():
    from give_drake.common.paths import DEFAULT_SCENARIO
    from give_drake.datasets.collection import PhaseInstruction
    from give_drake.policy.flow.processor_flow import words
    from give_drake.scenario import load_scenario

    prompt = load_scenario(DEFAULT_SCENARIO).prompt
    longest = 0
    for u in (50.0, 320.0, 600.0):                     # target left, centre, right
        phase = PhaseInstruction(prompt, (640, 480))
        longest = max(longest, len(words(phase.update("pointing", np.array([u, 300.0])))),
                      len(words(phase.update("open_palm", None))))
    assert 50 < longest <= FlowPolicyConfig().max_words


def test_state_noise_is_scaled_by_the_states_spread(dataset, tmp_path):
    opts = TrainOptions(dataset=dataset, out=tmp_path / "sn", state_noise=0.5, quiet=True)
    trainer = Trainer(opts, open_reader(dataset), TINY)
    state = torch.ones(4000, 14)
    noisy = trainer.noisy_state(state)
    spread = (noisy - state).std(0)
    assert torch.allclose(spread, 0.5 * trainer.model.state_std, rtol=0.1)
    quiet = Trainer(TrainOptions(dataset=dataset, out=tmp_path / "q", quiet=True),
                    open_reader(dataset), TINY)
    assert torch.equal(quiet.noisy_state(state), state)


def test_a_run_from_before_state_noise_was_recorded_still_resumes(run, dataset, tmp_path):
    opts, _ = run
    old = tmp_path / "old"
    shutil.copytree(opts.out, old)
    payload = torch.load(old / "checkpoint.pt", weights_only=True)
    del payload["training"]["options"]["state_noise"]
    del payload["training"]["options"]["cue_lead"]
    del payload["training"]["options"]["color_jitter"]
    torch.save(payload, old / "checkpoint.pt")
    step = payload["training"]["step"]
    summary = train(TrainOptions(**{**opts.__dict__, "out": old, "steps": step + 10}),
                    open_reader(dataset), TINY)
    assert summary["steps"] == step + 10
