"""The cue network: training reduces the loss on rendered frames, checkpoints resume, the ONNX export gives the
torch model's outputs, LearnedCues plugs into the completion, and the shipped model matches its card."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="the train extra (PyTorch) is not installed")

from calib.files import sha256_file  # noqa: E402
from grasp.depth.dataset import load_frame, open_dataset  # noqa: E402
from grasp.depth.learned_cues import DEFAULT_MODEL, LearnedCues  # noqa: E402
from grasp.depth.pipeline import complete  # noqa: E402
from grasp.learning.card import read_model_card  # noqa: E402
from grasp.learning.model import CueNet  # noqa: E402
from grasp.learning.train import TrainingOptions, train  # noqa: E402
from sim.photoreal.dataset import render_scenes  # noqa: E402

OPTIONS = TrainingOptions(epochs=2, steps_per_epoch=25, batch=2, crop_px=(64, 64), validation_px=(96, 64), width=8,
                          learning_rate=5e-3, threads=1)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("cue_frames")
    render_scenes(out, 3, seed=8, size_px=(96, 72), spp=4)
    return out


@pytest.fixture(scope="module")
def trained(frames, tmp_path_factory):
    model_path = tmp_path_factory.mktemp("model") / "cues.onnx"
    losses = []
    record = train([frames], model_path, OPTIONS, progress=lambda epoch, step, loss: losses.append(loss))
    return model_path, record, losses


def test_training_reduces_the_loss(trained):
    _, record, losses = trained
    assert len(losses) == OPTIONS.epochs * OPTIONS.steps_per_epoch
    assert np.mean(losses[-8:]) < 0.8 * np.mean(losses[:8])
    assert record["best"] is not None and record["epochs"][-1]["frames"] == [2, 1]


def test_training_resumes_from_its_checkpoint(trained, frames):
    model_path, record, _ = trained
    longer = TrainingOptions(**{**OPTIONS.__dict__, "epochs": OPTIONS.epochs + 1})
    resumed = train([frames], model_path, longer, resume=True)
    assert [e["epoch"] for e in resumed["epochs"]] == list(range(OPTIONS.epochs + 1))
    assert resumed["epochs"][0] == record["epochs"][0]


def test_onnx_export_gives_the_torch_outputs(trained):
    model_path, _, _ = trained
    state = torch.load(model_path.with_suffix(".training") / "best.pt", weights_only=False)
    model = CueNet(OPTIONS.width)
    model.load_state_dict(state["model"])
    model.eval()
    x = np.random.default_rng(0).standard_normal((1, 5, 96, 128)).astype(np.float32)
    with torch.no_grad():
        expected = model(torch.from_numpy(x)).numpy()
    session = LearnedCues(model_path).session()
    got = session.run(None, {"input": x})[0]
    assert np.max(np.abs(got - expected)) < 1e-4


def test_learned_cues_drive_the_completion(trained, frames):
    model_path, _, _ = trained
    dataset = open_dataset(frames)
    frame = load_frame(dataset, dataset.frames[0])
    cues = LearnedCues(model_path, network_width_px=96).cues_for(frame)
    assert cues.mask.shape == frame.raw_depth.shape and cues.provider == "learned"
    assert np.allclose(np.linalg.norm(cues.normals, axis=-1), 1, atol=1e-3)
    completed = complete(frame.rgb, frame.raw_depth, frame.intrinsics, cues)
    assert np.all(np.isfinite(completed)) and completed.shape == frame.raw_depth.shape


def test_shipped_model_matches_its_card():
    if not DEFAULT_MODEL.is_file():
        pytest.fail(f"the shipped cue model {DEFAULT_MODEL} is missing")
    card = read_model_card(DEFAULT_MODEL)
    assert card["sha256"] == sha256_file(DEFAULT_MODEL)
    assert card["training_command"].startswith("grasp train-cues")


def test_shipped_onnx_model_rebuilds_into_a_trainable_network(frames):
    """The exported model (batch norms folded) comes back as a CueNet that computes the same outputs in
    evaluation mode, and nearly the same in training mode, where a batch's statistics replace the measured ones."""
    from grasp.learning.from_onnx import cuenet_from_onnx

    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, (4, 5, 96, 128)).astype(np.float32)
    model = cuenet_from_onnx(DEFAULT_MODEL, torch.from_numpy(x))
    assert model.training
    session = LearnedCues(DEFAULT_MODEL).session()
    expected = session.run(None, {"input": x})[0]
    with torch.no_grad():
        training_mode = model(torch.from_numpy(x)).numpy()
        evaluation_mode = model.eval()(torch.from_numpy(x[:1])).numpy()
    assert np.max(np.abs(evaluation_mode - expected[:1])) < 1e-3 * np.max(np.abs(expected))
    assert np.max(np.abs(training_mode - expected)) < 1e-3 * np.max(np.abs(expected))


def test_training_continues_from_an_exported_model(trained, frames, tmp_path):
    """--init with an .onnx file starts where that model's best epoch ended: before any step, the rebuilt network's
    validation losses are those of the weights it was exported from."""
    from grasp.learning.data import FrameStore
    from grasp.learning.from_onnx import cuenet_from_onnx
    from grasp.learning.train import evaluate

    model_path, _, _ = trained
    exported = CueNet(OPTIONS.width)
    exported.load_state_dict(torch.load(model_path.with_suffix(".training") / "best.pt", weights_only=False)["model"])
    store = FrameStore([frames])
    store.refresh()
    x = torch.from_numpy(np.stack([s.rgb.transpose(2, 0, 1)[:1].repeat(5, 0)[:, :64, :64] for s in store.train])
                         .astype(np.float32) / 255)
    rebuilt = evaluate(cuenet_from_onnx(model_path, x), store.validation, OPTIONS)
    expected = evaluate(exported, store.validation, OPTIONS)
    assert rebuilt["total"] == pytest.approx(expected["total"], rel=1e-4)
    assert rebuilt["mask_iou"] == pytest.approx(expected["mask_iou"], abs=1e-3)
    continued = train([frames], tmp_path / "continued.onnx", TrainingOptions(**{**OPTIONS.__dict__, "epochs": 1}),
                      initial_weights=model_path)
    assert continued["initial_weights"] == str(model_path) and len(continued["epochs"]) == 1
