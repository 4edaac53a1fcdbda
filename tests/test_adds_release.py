"""ADDS's released test sets read directly, and the mapping route's unmapped names.

The released layout (docs/reference/datasets.md §1.3-1.4) is written here from the tiny world:
``day_val_451/<index>.png`` (the extraction's own M-crop test images, so the two routes can be compared frame by frame)
and ``day_val_451_gt/<index>.png`` (16-bit PNG, metres x 256, 1280x960).
"""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.config import ConfigError, RobotCarExtractConfig
from pipeline.data import depth_png, manifest
from pipeline.data.errors import DataError
from pipeline.data.robotcar import extract as ex
from pipeline.evaluation.testset import load_gt, read_test_set

DAY = "2014-12-09-13-21-02"


@pytest.fixture(scope="module")
def reference(tiny_tree, tmp_path_factory):
    """The day run extracted the usual way (its test chunk, GT built from lms_front)."""
    out = tmp_path_factory.mktemp("adds_ref") / "robotcar"
    cfg = RobotCarExtractConfig(runs={DAY: "day-clear"})
    ex.run_extract(cfg, tiny_tree / "robotcar", "M", out, workers=1, progress=False)
    df, _ = manifest.read_frames(out / ex.FRAMES_FILE)
    return out, df[(df.split == "test") & (df.role == "target")].sort_values("timestamp_us")


def write_release(reference, folder: Path, start: int = 30525) -> dict[str, str]:
    """The reference's test frames as an ADDS release; returns index -> reference frame_id."""
    out, test = reference
    gt_dir = folder.with_name(folder.name + "_gt")
    folder.mkdir(parents=True)
    gt_dir.mkdir()
    names = {}
    for k, row in enumerate(test.itertuples()):
        index = f"{start + k:010d}"
        shutil.copyfile(out / row.image, folder / f"{index}.png")
        gt = depth_png.decode_depth_png(out / row.gt_depth)  # 1280x960 m, as ADDS ships it
        cv2.imwrite(str(gt_dir / f"{index}.png"), np.round(gt * 256).astype(np.uint16))
        names[index] = row.frame_id
    return names


def test_release_is_read_as_the_runs_test_set_and_matches_the_extraction_route(tiny_tree, reference, tmp_path):
    names = write_release(reference, tmp_path / "adds" / "day_val_451")
    cfg = RobotCarExtractConfig(runs={DAY: "day-clear"}, adds_release={DAY: str(tmp_path / "adds" / "day_val_451")})
    out = tmp_path / "out"
    summary = ex.run_extract(cfg, tiny_tree / "robotcar", "M", out, workers=2, progress=False)
    df, meta = manifest.read_frames(out / ex.FRAMES_FILE)
    test = df[df.split == "test"]
    assert sorted(test["frame_id"]) == sorted(f"adds-{i}" for i in names)
    assert test["T_world_cam"].isna().all() and test["prev_id"].isna().all()
    assert summary["runs"][DAY]["test"] == len(names) and summary["runs"][DAY]["test_source"] == "adds_release"
    assert str(tmp_path / "adds" / "day_val_451") in meta["external_fingerprints"]
    # the training side is unchanged by where the test set comes from
    ref_out, ref_test = reference
    ref_df, _ = manifest.read_frames(ref_out / ex.FRAMES_FILE)
    assert list(df[df.split == "train"]["frame_id"]) == list(ref_df[ref_df.split == "train"]["frame_id"])
    # frame by frame: the same pixels and the same GT as the extraction route (GT within 1/256 m)
    ref_set, rel_set = read_test_set(ref_out, "robotcar"), read_test_set(out, "robotcar")
    ref_by_id = {f.frame_id: f for f in ref_set.frames}
    for frame in rel_set.frames:
        ref = ref_by_id[names[frame.frame_id.removeprefix("adds-")]]
        assert np.array_equal(cv2.imread(str(frame.image)), cv2.imread(str(ref.image)))
        a, b = load_gt(frame, rel_set), load_gt(ref, ref_set)
        assert np.array_equal(a > 0, b > 0) and np.abs(a - b).max() <= 1 / 256 + 1e-6


def test_release_images_of_full_size_are_cropped_and_other_shapes_refused(tiny_tree, reference, tmp_path):
    folder = tmp_path / "day_val_451"
    names = write_release(reference, folder)
    first = sorted(names)[0]
    small = cv2.imread(str(folder / f"{first}.png"))
    full = np.zeros((960, 1280, 3), np.uint8)
    full[160:800] = cv2.resize(small, (1280, 640), interpolation=cv2.INTER_NEAREST)
    cv2.imwrite(str(folder / f"{first}.png"), full)
    cfg = RobotCarExtractConfig(runs={DAY: "day-clear"}, adds_release={DAY: str(folder)})
    ex.run_extract(cfg, tiny_tree / "robotcar", "M", tmp_path / "a", workers=1, progress=False)
    got = cv2.imread(str(tmp_path / "a" / "images" / DAY / f"adds-{first}.png"))
    assert got.shape == small.shape and np.abs(got.astype(int) - small.astype(int)).mean() < 2.0
    cv2.imwrite(str(folder / f"{first}.png"), np.zeros((300, 500, 3), np.uint8))
    with pytest.raises(DataError, match=re.escape(str(folder / f"{first}.png")) + r": expected .*2:1 aspect.*500x300"):
        ex.run_extract(cfg, tiny_tree / "robotcar", "M", tmp_path / "b", workers=1, progress=False)
    assert not (tmp_path / "b").exists()
    # with skip_corrupt the frame is dropped and listed, the others are scored
    summary = ex.run_extract(cfg, tiny_tree / "robotcar", "M", tmp_path / "c", workers=1, progress=False,
                             skip_corrupt=True)
    assert [s["file"] for s in summary["skipped"]] == [str(folder / f"{first}.png")]
    df, _ = manifest.read_frames(tmp_path / "c" / ex.FRAMES_FILE)
    assert f"adds-{first}" not in set(df["frame_id"]) and (df.split == "test").sum() == len(names) - 1
    assert not (tmp_path / "c" / "gt" / DAY / f"adds-{first}.png").exists()


def test_release_refusals_are_one_line(tiny_tree, reference, tmp_path):
    folder = tmp_path / "day_val_451"
    names = write_release(reference, folder)
    cfg = RobotCarExtractConfig(runs={DAY: "day-clear"}, adds_release={DAY: str(folder)})
    with pytest.raises(ConfigError, match="released test images are in the M crop; got setting 'Mstar'"):
        ex.run_extract(cfg, tiny_tree / "robotcar", "Mstar", tmp_path / "o", workers=1, progress=False)
    listed = tmp_path / "val_files.txt"
    listed.write_text("".join(f"day_val_451/{i}\n" for i in sorted(names)[:2]) + "day_val_451/0000099999\n")
    with_list = RobotCarExtractConfig(runs={DAY: "day-clear"}, adds_release={DAY: str(folder)},
                                      test_list={DAY: str(listed)}, test_list_format="adds")
    with pytest.raises(DataError, match=re.escape(str(folder / "0000099999.png"))):
        ex.run_extract(with_list, tiny_tree / "robotcar", "M", tmp_path / "o", workers=1, progress=False)
    listed.write_text("".join(f"day_val_451/{i}\n" for i in sorted(names)[:2]))
    ex.run_extract(with_list, tiny_tree / "robotcar", "M", tmp_path / "listed", workers=1, progress=False)
    df, _ = manifest.read_frames(tmp_path / "listed" / ex.FRAMES_FILE)
    assert sorted(df[df.split == "test"]["frame_id"]) == [f"adds-{i}" for i in sorted(names)[:2]]
    (folder.with_name("day_val_451_gt") / f"{sorted(names)[0]}.png").unlink()
    with pytest.raises(DataError, match=r"day_val_451_gt/\d{10}\.png: expected the released GT"):
        ex.run_extract(cfg, tiny_tree / "robotcar", "M", tmp_path / "o", workers=1, progress=False)
    shutil.rmtree(folder.with_name("day_val_451_gt"))
    with pytest.raises(DataError, match=r"day_val_451_gt: expected the GT folder of day_val_451"):
        ex.run_extract(cfg, tiny_tree / "robotcar", "M", tmp_path / "o", workers=1, progress=False)
    assert not (tmp_path / "o").exists()


def test_mapping_route_counts_unmapped_names_by_prefix(tiny_tree, tmp_path):
    from pipeline.data.robotcar import raw

    table = raw.read_timestamps(tiny_tree / "robotcar" / DAY / "stereo.timestamps")
    t_a, t_b = int(table[-1, 0]), int(table[-2, 0])
    listed = tmp_path / "val_files.txt"
    listed.write_text("day_val_451/0000030525\nday_val_451/1128000001\nday_val_451/0000030526\n"
                      "day_val_451/1202000007\nday_val_451/1128000002\n")
    mapping = tmp_path / "1209_all_files.txt"
    mapping.write_text(f"0000030525 {t_a}\n0000030526 {t_b}\n")
    gt_dir = tmp_path / "day_val_451_gt"
    gt_dir.mkdir()
    for idx in ("0000030525", "0000030526"):
        cv2.imwrite(str(gt_dir / f"{idx}.png"), np.full((960, 1280), 2560, np.uint16))
    kw = dict(runs={DAY: "day-clear"}, test_list={DAY: str(listed)}, test_list_format="adds",
              adds_mapping={DAY: str(mapping)}, released_gt={DAY: str(gt_dir)}, released_gt_format="adds_png")
    with pytest.raises(DataError) as info:
        ex.run_extract(RobotCarExtractConfig(**kw), tiny_tree / "robotcar", "M", tmp_path / "o", workers=1,
                       progress=False)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{mapping}: expected every ADDS index of {listed} (5 names)")
    assert "got 3 not in the mapping (by prefix: 1128... 2, 1202... 1; first: 1128000001, 1202000007, 1128000002)" \
        in message
    assert "extract.robotcar.adds_release" in message and "adds_unmapped=skip to score the 2 mapped frames" in message
    summary = ex.run_extract(RobotCarExtractConfig(**kw, adds_unmapped="skip"), tiny_tree / "robotcar", "M",
                             tmp_path / "s", workers=1, progress=False)
    run = summary["runs"][DAY]
    assert run["test"] == 2 and run["adds_unmapped"] == {"listed": 5, "unmapped": 3,
                                                          "prefixes": {"1128": 2, "1202": 1},
                                                          "first": ["1128000001", "1202000007", "1128000002"]}
    assert json.loads((tmp_path / "s" / ex.SUMMARY_FILE).read_text())["runs"][DAY]["adds_unmapped"]["unmapped"] == 3
