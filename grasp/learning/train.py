"""`grasp train-cues`: trains CueNet from scratch on rendered frames, with a validation split, checkpoints after
every epoch (model, optimiser, schedule, epoch, random state) so an interrupted run continues with --resume, a
progress bar with the loss, and the ONNX export of the best validation model.

Losses: the mask by binary cross-entropy with positives weighted up, plus a soft Dice term; boundaries by
cross-entropy with the two boundary classes weighted up (they are thin); normals by 1 - cosine over the pixels with
known normals, twice as heavy on the transparent surfaces, where the depth has to come from them.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from calib.files import atomic_write_bytes, atomic_write_text, utc_now_iso
from grasp.depth.cue_inputs import BOUNDARIES, INPUT_CHANNELS, MASK, NORMALS
from grasp.learning.data import FrameStore, augmented_crop, full_frame
from grasp.learning.from_onnx import cuenet_from_onnx
from grasp.learning.model import CueNet, parameter_count

CHECKPOINT, BEST, RECORD = "checkpoint.pt", "best.pt", "record.json"  # in the training folder beside the model


def training_folder(out_path) -> Path:
    """The folder of a run's checkpoints, best weights and record: MODEL.training beside the model."""
    return Path(out_path).with_suffix(".training")


def _scratch_path(model_path: Path) -> Path:
    """Where the ONNX export is written before it is moved to model_path: MODEL.onnx.partial beside it."""
    return model_path.with_name(model_path.name + ".partial")


def written_files(out_path) -> dict:
    """Every file a run for out_path writes besides the model, by what it is (checked before it starts)."""
    folder = training_folder(out_path)
    return {"the export's scratch file beside --out": _scratch_path(Path(out_path)),
            "the checkpoint beside --out": folder / CHECKPOINT, "the best weights beside --out": folder / BEST,
            "the training record beside --out": folder / RECORD}


@dataclass(frozen=True)
class TrainingOptions:
    """Epochs, steps per epoch, batch size, crop size (px), validation size (px), learning rate, network width,
    worker threads, seed."""

    epochs: int = 20
    steps_per_epoch: int = 100
    batch: int = 8
    crop_px: tuple[int, int] = (160, 128)
    validation_px: tuple[int, int] = (320, 256)
    learning_rate: float = 2e-3
    width: int = 12
    threads: int = 2
    seed: int = 0


def cue_losses(output: torch.Tensor, mask, boundary, normals) -> dict[str, torch.Tensor]:
    """The three loss terms (see the module docstring) for a batch."""
    mask_logit = output[:, MASK][:, 0]
    bce = F.binary_cross_entropy_with_logits(mask_logit, mask, pos_weight=torch.tensor(3.0))
    probability = torch.sigmoid(mask_logit)
    dice = 1 - (2 * (probability * mask).sum() + 1) / (probability.sum() + mask.sum() + 1)
    boundary_loss = F.cross_entropy(output[:, BOUNDARIES], boundary, weight=torch.tensor([1.0, 8.0, 8.0]))
    predicted = F.normalize(output[:, NORMALS], dim=1)
    known = (normals.abs().sum(1) > 0).float()
    weight = known * (1 + mask)
    normal_loss = ((1 - (predicted * normals).sum(1)) * weight).sum() / weight.sum().clamp(min=1)
    return {"mask": bce + dice, "boundary": boundary_loss, "normals": normal_loss}


def _learning_rate_factor(step: int, total_steps: int) -> float:
    """Linear warm-up over the first 5 % of the steps, then a cosine decay to 5 % of the peak."""
    warmup = max(1, total_steps // 20)
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total_steps - warmup))
    return 0.05 + 0.95 * 0.5 * (1 + np.cos(np.pi * progress))


def _batch(samples, options: TrainingOptions, rng: np.random.Generator):
    picks = [augmented_crop(samples[i], options.crop_px, rng) for i in rng.integers(0, len(samples), options.batch)]
    return [torch.from_numpy(np.stack(parts)) for parts in zip(*picks)]


def evaluate(model, samples, options: TrainingOptions) -> dict[str, float]:
    """Mean losses and mask IoU over whole validation frames."""
    model.eval()
    totals, intersection, union = {}, 0.0, 0.0
    with torch.no_grad():
        for sample in samples:
            x, mask, boundary, normals = (torch.from_numpy(a[None]) for a in full_frame(sample, options.validation_px))
            output = model(x)
            for name, value in cue_losses(output, mask, boundary, normals).items():
                totals[name] = totals.get(name, 0.0) + float(value)
            predicted = output[:, MASK][:, 0] > 0
            intersection += float((predicted & (mask > 0.5)).sum())
            union += float((predicted | (mask > 0.5)).sum())
    result = {name: value / max(len(samples), 1) for name, value in totals.items()}
    result["mask_iou"] = intersection / max(union, 1.0)
    result["total"] = sum(result[k] for k in ("mask", "boundary", "normals"))
    model.train()
    return result


def export_onnx(model: CueNet, path: Path, size_px=(320, 256)) -> None:
    """Write the model as ONNX (opset 17, dynamic height and width), atomically."""
    model.eval()
    example = torch.zeros(1, INPUT_CHANNELS, size_px[1], size_px[0])
    scratch = _scratch_path(path)
    torch.onnx.export(model, example, str(scratch), input_names=["input"], output_names=["cues"], opset_version=17,
                      dynamic_axes={"input": {0: "n", 2: "h", 3: "w"}, "cues": {0: "n", 2: "h", 3: "w"}},
                      dynamo=False)
    atomic_write_bytes(path, scratch.read_bytes())
    scratch.unlink()


def _initial_model(initial_weights, store: FrameStore, options: TrainingOptions) -> CueNet:
    """A fresh CueNet, or the weights of an earlier run: its best.pt / checkpoint.pt, or an exported .onnx model
    (rebuilt with batch statistics measured on a batch of training crops)."""
    if initial_weights is None:
        return CueNet(options.width)
    if Path(initial_weights).suffix.lower() == ".onnx":
        store.refresh()
        if not store.train:
            raise ValueError(f"no training frames to start {initial_weights} from")
        x, *_ = _batch(store.train, TrainingOptions(batch=32, crop_px=options.crop_px), np.random.default_rng(1))
        return cuenet_from_onnx(initial_weights, x)
    model = CueNet(options.width)
    model.load_state_dict(torch.load(initial_weights, weights_only=False)["model"])
    return model


def train(data_folders, out_path, options: TrainingOptions = TrainingOptions(), resume: bool = False,
          progress=None, initial_weights=None) -> dict:
    """Train on the frames of data_folders, checkpointing beside out_path; export the best model to out_path
    (ONNX). initial_weights (a best.pt or checkpoint.pt of an earlier run of the same width, or an exported .onnx
    model) starts from that model instead of from scratch. Returns the training record (options, per-epoch losses, best validation
    metrics)."""
    out_path = Path(out_path)
    work = training_folder(out_path)
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(options.threads)
    torch.manual_seed(options.seed)
    store = FrameStore(data_folders)
    model = _initial_model(initial_weights, store, options)
    optimiser = torch.optim.AdamW(model.parameters(), lr=options.learning_rate, weight_decay=1e-4)
    total_steps = options.epochs * options.steps_per_epoch
    schedule = torch.optim.lr_scheduler.LambdaLR(optimiser, lambda step: _learning_rate_factor(step, total_steps))
    record = {"options": asdict(options), "parameters": parameter_count(model), "epochs": [], "best": None,
              "started_at": utc_now_iso(), "initial_weights": None if initial_weights is None else str(initial_weights)}
    rng = np.random.default_rng(options.seed)
    start_epoch = 0
    checkpoint_path = work / CHECKPOINT
    if resume and checkpoint_path.is_file():
        state = torch.load(checkpoint_path, weights_only=False)
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        schedule.load_state_dict(state["schedule"])
        record, start_epoch = state["record"], state["epoch"] + 1
        rng.bit_generator.state = state["rng"]
    best_state = torch.load(work / BEST, weights_only=False) if resume and (work / BEST).is_file() else None
    for epoch in range(start_epoch, options.epochs):
        store.refresh()
        if not store.train or not store.validation:
            raise ValueError(f"not enough frames in {', '.join(map(str, data_folders))}: need training and "
                             f"validation frames (every tenth scene validates)")
        started, running = time.time(), {}
        for step in range(options.steps_per_epoch):
            x, mask, boundary, normals = _batch(store.train, options, rng)
            losses = cue_losses(model(x), mask, boundary, normals)
            loss = losses["mask"] + losses["boundary"] + losses["normals"]
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            for name, value in losses.items():
                running[name] = running.get(name, 0.0) + float(value.detach())
            progress and progress(epoch, step, float(loss))
        validation = evaluate(model, store.validation, options)
        entry = {"epoch": epoch, "train": {k: v / options.steps_per_epoch for k, v in running.items()},
                 "validation": validation, "frames": [len(store.train), len(store.validation)],
                 "seconds": round(time.time() - started, 1)}
        record["epochs"].append(entry)
        if record["best"] is None or validation["total"] < record["best"]["validation"]["total"]:
            record["best"] = entry
            best_state = {"model": model.state_dict(), "epoch": epoch}
            torch.save(best_state, work / BEST)
        torch.save({"model": model.state_dict(), "optimiser": optimiser.state_dict(),
                    "schedule": schedule.state_dict(), "epoch": epoch, "record": record,
                    "rng": rng.bit_generator.state}, checkpoint_path)
        atomic_write_text(work / RECORD, json.dumps(record, indent=2))
    if best_state is not None:
        model.load_state_dict(best_state["model"])
    export_onnx(model, out_path)
    record["finished_at"] = utc_now_iso()
    atomic_write_text(work / RECORD, json.dumps(record, indent=2))
    return record
