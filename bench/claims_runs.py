"""Where ``bench/claims.py`` reads its runs from: this repository's DVC experiments, or a folder of copies.

A *run* is one experiment: ``{name, rev, params, metrics}`` (params.yaml and every JSON under ``metrics/`` as its
commit holds them), its per-image table of each dataset (``reports/<dataset>_per_image.csv`` with a ``cluster``
column: the test image's cluster, :mod:`pipeline.evaluation.clusters`) and the summary of its test set.

* :class:`ExperimentRuns` reads the experiments' ``refs/exps`` commits with git, and the frames table they were
  evaluated on from the local DVC cache (for the test-set summary, and for the clusters of per-image CSVs that
  predate their ``cluster`` column). It only works on the machine that ran the experiments.
* :class:`FolderRuns` reads a folder that :func:`export_run` wrote from them, one sub-folder per experiment::

      <folder>/<experiment>/source.json              {"experiment": ..., "rev": ...}
      <folder>/<experiment>/params.yaml
      <folder>/<experiment>/metrics/...json          as committed in the experiment
      <folder>/<experiment>/<dataset>_per_image.csv  with the cluster column
      <folder>/<experiment>/<dataset>_test_set.json  test frames per condition (and metres of street / scenes)

  Committed in the repository (``reports/bench_claims_runs/``), it rebuilds the report from a clone alone.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pandas as pd
import yaml

from pipeline.evaluation.clusters import frame_clusters
from pipeline.evaluation.experiments import dotted_get, per_image_table, with_clusters

ROOT = Path(__file__).resolve().parents[1]


def _git_show(rev: str, path: str) -> str | None:
    out = subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True, cwd=ROOT)
    return out.stdout if out.returncode == 0 else None


def experiment_refs() -> dict[str, str]:
    """Experiment name -> commit, from the ``refs/exps`` namespace DVC keeps (the last one wins for a name)."""
    out = subprocess.run(["git", "for-each-ref", "refs/exps", "--format=%(objectname) %(refname)"],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    refs = {}
    for line in out.stdout.splitlines():
        sha, ref = line.split(" ", 1)
        refs[ref.rsplit("/", 1)[-1]] = sha
    return refs


def experiment_row(name: str, rev: str) -> dict:
    """``{name, rev, params, metrics}`` of one experiment commit, read with git (params.yaml and every JSON
    under metrics/ as committed): the rows ``dvc exp show`` would give, without walking every commit."""
    params = yaml.safe_load(_git_show(rev, "params.yaml") or "{}")
    listing = subprocess.run(["git", "ls-tree", "-r", "--name-only", rev, "metrics/"], capture_output=True,
                             text=True, cwd=ROOT, check=True).stdout.split()
    metrics = {}
    for path in listing:
        if path.endswith(".json"):
            try:
                metrics[path] = json.loads(_git_show(rev, path) or "{}")
            except json.JSONDecodeError:
                continue
    return {"name": name, "rev": rev, "params": params, "metrics": metrics}


def cached_file(rev: str, out_path: str, relpath: str) -> Path | None:
    """A file of a DVC-tracked output folder ``out_path`` as experiment ``rev`` left it in the local cache."""
    lock = _git_show(rev, "dvc.lock")
    if lock is None:
        return None
    for stage in (yaml.safe_load(lock).get("stages") or {}).values():
        for out in stage.get("outs") or []:
            if out.get("path") == out_path and str(out.get("md5", "")).endswith(".dir"):
                md5 = out["md5"][:-4]
                listing = ROOT / ".dvc" / "cache" / "files" / "md5" / md5[:2] / (md5[2:] + ".dir")
                if not listing.is_file():
                    return None
                for entry in json.loads(listing.read_text()):
                    if entry["relpath"] == relpath:
                        f = ROOT / ".dvc" / "cache" / "files" / "md5" / entry["md5"][:2] / entry["md5"][2:]
                        return f if f.is_file() else None
    return None


def test_set(frames: pd.DataFrame | None) -> dict:
    """Test frames per condition, and (RobotCar) the metres of street they span / (nuScenes) test scenes."""
    if frames is None:
        return {}
    dataset = str(frames["dataset"].iloc[0])
    test = frames[(frames["split"] == "test") & (frames["role"] == "target")]
    train = frames[(frames["split"] == "train") & (frames["role"] == "target")]
    out: dict = {"train_targets": {c: int(n) for c, n in train.groupby("condition").size().items()}}
    for cond, group in test.groupby("condition"):
        group = group.sort_values("timestamp_us")
        entry: dict = {"frames": int(len(group)), "sequences": int(group["sequence"].nunique())}
        if dataset == "robotcar":
            pos = np.stack([np.asarray(t, dtype=float).reshape(4, 4)[:3, 3] for t in group["T_world_cam"]])
            entry["span_m"] = float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())
        out[str(cond)] = entry
    return out


class ExperimentRuns:
    """Runs from this repository's experiment refs (module docstring). ``cluster_params(params)`` gives the
    (stretch metres, fallback frames) that label an older per-image CSV's images from its frames table."""

    def __init__(self, cluster_params: Callable[[dict], tuple[float, int]]) -> None:
        self.refs = experiment_refs()
        self.cluster_params = cluster_params

    def names(self) -> list[str]:
        return sorted(self.refs)

    def row(self, name: str) -> dict:
        return experiment_row(name, self.refs[name])

    def frames(self, row: dict, dataset: str) -> Optional[pd.DataFrame]:
        f = cached_file(row["rev"], f"data/interim/{dataset}", "frames.parquet")
        return pd.read_parquet(f) if f is not None else None

    def per_image(self, row: dict, dataset: str) -> Optional[pd.DataFrame]:
        path = f"reports/{dataset}_per_image.csv"
        table = per_image_table(row["rev"], path)
        if table is None or "cluster" in table.columns:
            return table
        frames = self.frames(row, dataset)
        clusters = frame_clusters(frames, *self.cluster_params(row["params"])) if frames is not None else None
        return with_clusters(table, clusters, f"{path} of {row['name']}")

    def test_set(self, row: dict, dataset: str) -> dict:
        return test_set(self.frames(row, dataset))


class FolderRuns:
    """Runs from a folder :func:`export_run` wrote (module docstring)."""

    def __init__(self, folder: Path) -> None:
        if not folder.is_dir():
            raise FileNotFoundError(f"no folder of runs at {folder}")
        self.folder = folder

    def names(self) -> list[str]:
        return sorted(d.name for d in self.folder.iterdir() if (d / "params.yaml").is_file())

    def row(self, name: str) -> dict:
        d = self.folder / name
        source = json.loads((d / "source.json").read_text()) if (d / "source.json").is_file() else {}
        metrics = {f.relative_to(d).as_posix(): json.loads(f.read_text())
                   for f in sorted((d / "metrics").rglob("*.json"))}
        return {"name": name, "rev": source.get("rev", ""), "params": yaml.safe_load((d / "params.yaml").read_text()),
                "metrics": metrics}

    def per_image(self, row: dict, dataset: str) -> Optional[pd.DataFrame]:
        f = self.folder / row["name"] / f"{dataset}_per_image.csv"
        return pd.read_csv(f, dtype={"frame_id": str, "cluster": str}) if f.is_file() else None

    def test_set(self, row: dict, dataset: str) -> dict:
        f = self.folder / row["name"] / f"{dataset}_test_set.json"
        return json.loads(f.read_text()) if f.is_file() else {}


def export_run(runs, row: dict, datasets: list[str], folder: Path) -> None:
    """Write one run (its params, metrics, and the per-image table and test set of each of ``datasets``) under
    ``folder/<experiment>/`` in the layout :class:`FolderRuns` reads."""
    d = folder / row["name"]
    d.mkdir(parents=True, exist_ok=True)
    (d / "source.json").write_text(json.dumps({"experiment": row["name"], "rev": row["rev"]}, indent=2) + "\n")
    (d / "params.yaml").write_text(yaml.safe_dump(row["params"], sort_keys=False))
    for path, tree in row["metrics"].items():
        (d / path).parent.mkdir(parents=True, exist_ok=True)
        (d / path).write_text(json.dumps(tree, indent=2) + "\n")
    for dataset in datasets:
        table = runs.per_image(row, dataset)
        if table is not None:
            table.to_csv(d / f"{dataset}_per_image.csv", index=False)
        summary = runs.test_set(row, dataset)
        if summary:
            (d / f"{dataset}_test_set.json").write_text(json.dumps(summary, indent=2) + "\n")


def cluster_params_of(params: dict, default: tuple[float, int]) -> tuple[float, int]:
    """(eval.cluster_stretch_m, eval.cluster_fallback_frames) of an experiment's params, else ``default``."""
    stretch = dotted_get(params, "eval.cluster_stretch_m")
    fallback = dotted_get(params, "eval.cluster_fallback_frames")
    return (float(stretch) if stretch is not None else default[0],
            int(fallback) if fallback is not None else default[1])
