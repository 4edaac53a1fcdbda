"""Known answers where the training step meets the dataset and the geometry.

On the tiny synthetic RobotCar world, whose renderer also wrote the exact depth of every frame
(``<run>/synthetic_gt/depth/<t>.png``): the transforms the step uses are ``inv(T_world_source) @
T_world_target`` of the extracted poses; warping the batch's source images with them and the exact depth
reproduces the target far better than the identity or the reversed motion (also for a mirrored sample);
a pose net that returns the true motion gives the same transforms and the same loss as the GT-pose path;
and L_sd is Eq. 9 on the scaled disparities, zero for identical views and added with its weight.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy.spatial.transform import Rotation

from pipeline.config import AugmentConfig, LossConfig, ModelConfig
from pipeline.data.depth_png import decode_depth_png
from pipeline.data.manifest import pose_matrix, read_frames
from pipeline.geometry.warp import disp_to_depth, warp
from pipeline.models.depth_net import DepthNet
from pipeline.train.step import SOURCES, source_poses, training_losses

SIZE = (96, 64)  # training input [W, H]
NO_JITTER = dict(colour_probability=0.0)


def _dataset(tiny_robotcar, flip: bool):
    from pipeline.data.pairs import read_pairs
    from pipeline.train.dataset import TrainDataset
    from pipeline.train.samples import training_table

    frames, _ = read_frames(tiny_robotcar["frames"] / "frames.parquet")
    pairs, meta = read_pairs(tiny_robotcar["pairs"])
    table, poses, _, hard = training_table("translated", pairs, meta, frames, tiny_robotcar["frames"])
    augment = AugmentConfig(flip_probability=1.0 if flip else 0.0, **NO_JITTER)
    return TrainDataset(table, poses, hard, SIZE, augment, 0), table, frames


def _batch(ds, rows, views):
    items = [ds[(i, v, 0)] for i, v in zip(rows, views)]
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def _exact_depth(tiny_tree: Path, image: str, crop, flip: bool) -> np.ndarray:
    """The renderer's depth of an extracted frame, cropped like the extraction and resized to SIZE."""
    path = Path(image)
    raw = decode_depth_png(tiny_tree / "robotcar" / path.parent.name / "synthetic_gt" / "depth" / f"{path.stem}.png")
    x0, y0, w, h = crop
    depth = cv2.resize(raw[y0:y0 + h, x0:x0 + w], SIZE, interpolation=cv2.INTER_NEAREST)
    return depth[:, ::-1].copy() if flip else depth


def _photometric(batch, depth: torch.Tensor, poses: dict) -> float:
    """Mean |warped source - target| over the pixels with depth that both sources see."""
    target = batch["easy"][:, 0]
    errors, masks = [], []
    for slot in SOURCES:
        warped, valid = warp(batch["easy"][:, slot], depth, poses[slot], batch["K"], batch["inv_K"])
        errors.append((warped - target).abs().mean(1, keepdim=True))
        masks.append(valid)
    mask = masks[0] & masks[1] & (depth > 0)
    return float(torch.cat(errors, 1)[mask.expand(-1, 2, -1, -1)].mean())


@pytest.mark.parametrize("flip", [False, True])
def test_the_steps_gt_transforms_are_the_extracted_relative_poses_and_explain_the_images(tiny_robotcar, tiny_tree,
                                                                                         flip):
    ds, table, frames = _dataset(tiny_robotcar, flip)
    rows = list(range(min(4, len(table))))
    batch = _batch(ds, rows, ["identity"] * len(rows))
    poses, _ = source_poses(batch, None, "gt")
    by_id = frames.set_index("frame_id")["T_world_cam"]
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    for b, i in enumerate(rows):
        target = pose_matrix(by_id[table.iloc[i]["target_id"]])
        for slot, col in ((1, "prev_id"), (2, "next_id")):
            expected = np.linalg.inv(pose_matrix(by_id[table.iloc[i][col]])) @ target
            if flip:  # the mirrored images are explained by the mirrored motion
                expected = mirror @ expected @ mirror
            np.testing.assert_allclose(poses[slot][b].double().numpy(), expected, atol=1e-5)
    _, meta = read_frames(tiny_robotcar["frames"] / "frames.parquet")
    crop = meta["setting"]["crop"]
    depth = torch.from_numpy(np.stack([_exact_depth(tiny_tree, table.iloc[i]["easy_target"], crop, flip)
                                       for i in rows]))[:, None].float()
    identity = {s: torch.eye(4).expand(len(rows), 4, 4) for s in SOURCES}
    reversed_ = {s: torch.linalg.inv(p) for s, p in poses.items()}
    true_error, still, backwards = (_photometric(batch, depth, p) for p in (poses, identity, reversed_))
    # measured (unflipped): 0.0200 true motion, 0.0328 identity, 0.0436 reversed; a slot or direction mix-up
    # lands at the identity's or the reversed motion's figure
    assert true_error < 0.8 * still and true_error < 0.8 * backwards, (true_error, still, backwards)


class TrueMotionPoseNet(torch.nn.Module):
    """Returns, for each (a, b) image pair, Monodepth2's parameters of the true motion ``inv(T_world_b) @
    T_world_a``, finding a and b among their sample's frames by their pixels (it knows nothing of slots or
    of which pair is inverted)."""

    def __init__(self, batch: dict) -> None:
        super().__init__()
        self.frames, self.poses = batch["easy_aug"], batch["T_world_cam"].double()

    def _which(self, image: torch.Tensor, b: int) -> int:
        matches = [j for j in range(self.frames.shape[1]) if torch.equal(image, self.frames[b, j])]
        assert len(matches) == 1, "an input that is not one frame of its sample"
        return matches[0]

    def forward(self, first: torch.Tensor, second: torch.Tensor):
        axisangles, translations = [], []
        for n, (a, b) in enumerate(zip(first, second)):
            sample = n % self.frames.shape[0]  # pairs are stacked pair kind by pair kind, samples in order
            ja, jb = self._which(a, sample), self._which(b, sample)
            motion = torch.linalg.inv(self.poses[sample, jb]) @ self.poses[sample, ja]
            axisangles.append(Rotation.from_matrix(motion[:3, :3].numpy()).as_rotvec())
            translations.append(motion[:3, 3].numpy())
        return (torch.from_numpy(np.stack(axisangles)).float(), torch.from_numpy(np.stack(translations)).float())


def test_a_pose_net_returning_the_true_motion_gives_the_gt_transforms_and_loss(tiny_robotcar):
    ds, table, _ = _dataset(tiny_robotcar, flip=False)
    batch = _batch(ds, [0, 1], ["night", "identity"])
    stub = TrueMotionPoseNet(batch)
    learned, _ = source_poses(batch, stub, "learned")
    gt, _ = source_poses(batch, None, "gt")
    for slot in SOURCES:
        torch.testing.assert_close(learned[slot], gt[slot], atol=2e-5, rtol=0)
    torch.manual_seed(0)
    net = DepthNet(ModelConfig(gcpa=False)).eval()
    cfg = LossConfig(velocity_weight=0.0)

    def total(pose_net, source):
        gen = torch.Generator().manual_seed(0)
        return training_losses(batch, net, pose_net, ModelConfig(gcpa=False), cfg, source, gen).logs

    with torch.no_grad():
        a, b = total(stub, "learned"), total(None, "gt")
    assert a["total"] == pytest.approx(b["total"], rel=1e-5)
    assert a["photometric/0"] == pytest.approx(b["photometric/0"], rel=1e-5)


def test_sd_is_eq9_on_the_scaled_disparities_of_translated_samples_only(tiny_robotcar):
    ds, table, _ = _dataset(tiny_robotcar, flip=False)
    batch = _batch(ds, [0, 1, 2], ["night", "night", "identity"])
    # the tiny world's stand-in translations are copies of the day images: make sample 0's hard view differ
    batch["hard"][0] = (batch["hard"][0] * 0.4).clamp(0, 1)
    model = ModelConfig(gcpa=False)
    torch.manual_seed(0)
    net = DepthNet(model).eval()

    def run(weight):
        gen = torch.Generator().manual_seed(0)
        with torch.no_grad():
            return training_losses(batch, net, None, model, LossConfig(sd_weight=weight), "gt", gen).logs

    logs = run(4.0)
    with torch.no_grad():
        hard, easy = net(batch["hard"]), net(batch["easy_aug"][:, 0])
    expected = []
    for s in model.scales:
        dh, _ = disp_to_depth(hard[s].float(), model.min_depth, model.max_depth)
        de, _ = disp_to_depth(easy[s].float(), model.min_depth, model.max_depth)
        per_sample = ((dh - de) ** 2).flatten(1).mean(1)  # Eq. 9 read as the per-pixel mean squared error
        assert per_sample[1] == 0 and per_sample[2] == 0  # identical views (sample 2 is not even translated)
        expected.append(float(per_sample[:2].mean()))  # translated samples: 0 and 1
        assert logs[f"distillation/{s}"] == pytest.approx(expected[-1], rel=1e-5)
    assert min(expected) > 0
    without = run(0.0)
    assert "distillation/0" not in without
    # (float32 totals of ~0.05: the difference is good to ~1e-8)
    assert logs["total"] - without["total"] == pytest.approx(4.0 * np.mean(expected), abs=2e-8)
    # the gradient pulls the hard branch's disparity towards the easy one's (Eq. 9's sign)
    scaled = disp_to_depth(hard[0].float(), model.min_depth, model.max_depth)[0][:1].requires_grad_(True)
    target = disp_to_depth(easy[0].float(), model.min_depth, model.max_depth)[0][:1]
    from pipeline.losses import self_distillation_loss

    self_distillation_loss(scaled, target, torch.tensor([True])).backward()
    step = -scaled.grad
    assert float((step * (target - scaled.detach())).sum()) > 0
    assert F.mse_loss(scaled.detach() + 1e3 * step, target) < F.mse_loss(scaled.detach(), target)


def test_a_mirrored_sample_warps_as_the_mirror_of_the_sample(tiny_robotcar):
    """Flip augmentation mirrors images, intrinsics and poses together: warping the mirrored sample gives the
    mirror of the unmirrored warp, for any depth. The principal point is moved off-centre first: the tiny
    RobotCar crop's is central, where a missing cx mirror changes nothing and would go unseen."""
    (plain, _, _), (mirrored, _, _) = _dataset(tiny_robotcar, flip=False), _dataset(tiny_robotcar, flip=True)
    for ds in (plain, mirrored):
        ds.table["cx"] = ds.table["cx"] + 60.0
    a, b = _batch(plain, [0, 1], ["identity"] * 2), _batch(mirrored, [0, 1], ["identity"] * 2)
    assert torch.equal(b["easy"], a["easy"].flip(-1))
    assert not torch.allclose(a["K"], b["K"])  # off-centre: the mirrored principal point moved
    depth = 2.0 + 30.0 * torch.rand(2, 1, SIZE[1], SIZE[0], generator=torch.Generator().manual_seed(0))
    poses_a, _ = source_poses(a, None, "gt")
    poses_b, _ = source_poses(b, None, "gt")
    for slot in SOURCES:
        warped_a, valid_a = warp(a["easy"][:, slot], depth, poses_a[slot], a["K"], a["inv_K"])
        warped_b, valid_b = warp(b["easy"][:, slot], depth.flip(-1), poses_b[slot], b["K"], b["inv_K"])
        assert valid_a.float().mean() > 0.5
        torch.testing.assert_close(warped_b, warped_a.flip(-1), atol=2e-4, rtol=0)
        assert (valid_b == valid_a.flip(-1)).float().mean() > 0.999
