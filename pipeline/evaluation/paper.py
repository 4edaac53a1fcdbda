"""The published numbers of the PromptMono paper (ICCV 2025), copied as data for the reports.

All of them were measured on the REAL datasets (Oxford RobotCar ADDS test lists: 451 day / 411 night
frames; nuScenes val: 4449 day-clear / 602 night / 968 day-rain keyframes); a run on the synthetic world
is not comparable to them. Source: the paper's Tables 1-4, restated in ``docs/reference/paper.md`` §4.3-4.4.

Train-data notation of the paper: M = monocular 512x256, M* = monocular 576x320, v = weak velocity
supervision; d = day-clear, n = night, r = day-rain frames, T(.) = translated data.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Table 1 metric order: Error absRel sqRel RMSE RMSElog | Accuracy delta < 1.25^k
TABLE1_METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
#: Table 2 metrics per condition
TABLE2_METRICS = ("abs_rel", "rmse", "a1")
TABLE2_CONDITIONS = ("day-clear", "night", "day-rain")
#: Tables 3-4 metrics, all at 60 m on RobotCar
ABLATION_METRICS = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1")
ABLATION_CAP_M = 60.0


@dataclass(frozen=True)
class PaperRow:
    method: str
    frames: str  # M | M* | M*v
    data: str  # d | n | dn | dnr | dT(n) | dT(nr)
    backbone: str
    values: dict[str, float]
    condition: str = ""  # Table 1 / 3 / 4: day | night
    cap_m: float = 0.0  # Table 1: 40 | 60


def _row(condition: str, cap: float, method: str, frames: str, data: str, backbone: str, *values: float) -> PaperRow:
    return PaperRow(method, frames, data, backbone, dict(zip(TABLE1_METRICS, values, strict=True)), condition, cap)


# Table 1 "Comparison on the Oxford RobotCar dataset" (docs/reference/paper.md §4.3).
TABLE1: tuple[PaperRow, ...] = (
    # Day, 40 m
    _row("day", 40, "Monodepth2", "M", "d", "ResNet18", 0.117, 0.673, 3.747, 0.161, 0.867, 0.973, 0.991),
    _row("day", 40, "Monodepth2", "M", "n", "ResNet18", 0.306, 2.313, 5.468, 0.325, 0.545, 0.842, 0.937),
    _row("day", 40, "ADDS", "M", "dT(n)", "ResNet18", 0.109, 0.584, 3.578, 0.153, 0.880, 0.976, 0.992),
    _row("day", 40, "PromptMono (Ours)", "M", "dT(n)", "ResNet18", 0.105, 0.570, 3.347, 0.147, 0.884, 0.976, 0.993),
    # Day, 60 m
    _row("day", 60, "Monodepth2", "M", "d", "ResNet18", 0.124, 0.931, 5.208, 0.178, 0.844, 0.963, 0.989),
    _row("day", 60, "Monodepth2", "M", "n", "ResNet18", 0.294, 2.533, 7.278, 0.338, 0.541, 0.831, 0.934),
    _row("day", 60, "ADDS", "M", "dT(n)", "ResNet18", 0.115, 0.794, 4.855, 0.168, 0.863, 0.967, 0.989),
    _row("day", 60, "PromptMono (Ours)", "M", "dT(n)", "ResNet18", 0.111, 0.784, 4.692, 0.161, 0.867, 0.968, 0.990),
    # Night, 40 m
    _row("night", 40, "Monodepth2", "M", "d", "ResNet18", 0.477, 5.389, 9.163, 0.466, 0.351, 0.635, 0.826),
    _row("night", 40, "Monodepth2", "M", "n", "ResNet18", 0.661, 25.213, 12.187, 0.553, 0.551, 0.849, 0.914),
    _row("night", 40, "Monodepth2+CycleGAN", "M", "d", "ResNet18", 0.246, 2.870, 7.377, 0.289, 0.672, 0.890, 0.950),
    _row("night", 40, "ADDS", "M", "dT(n)", "ResNet18", 0.233, 2.344, 6.859, 0.270, 0.631, 0.908, 0.962),
    _row("night", 40, "PromptMono (Ours)", "M", "dT(n)", "ResNet18", 0.206, 2.057, 6.497, 0.246, 0.736, 0.917, 0.966),
    # Night, 60 m
    _row("night", 60, "Monodepth2", "M", "d", "ResNet18", 0.432, 5.366, 11.267, 0.463, 0.361, 0.653, 0.839),
    _row("night", 60, "Monodepth2", "M", "n", "ResNet18", 0.580, 21.446, 12.771, 0.521, 0.552, 0.840, 0.920),
    _row("night", 60, "Monodepth2+CycleGAN", "M", "d", "ResNet18", 0.244, 3.202, 9.427, 0.306, 0.644, 0.872, 0.946),
    _row("night", 60, "ADDS", "M", "dT(n)", "ResNet18", 0.231, 2.674, 8.800, 0.286, 0.620, 0.892, 0.956),
    _row("night", 60, "PromptMono (Ours)", "M", "dT(n)", "ResNet18", 0.209, 2.474, 8.591, 0.265, 0.704, 0.898, 0.962),
    # Night, 60 m, M* 576x320, ResNet-50 (the RNW/STEPS protocol)
    _row("night", 60, "RNW", "M*", "dn", "ResNet50", 0.185, 1.894, 7.319, 0.246, 0.735, 0.910, 0.965),
    _row("night", 60, "STEPS", "M*", "dn", "ResNet50", 0.170, 1.686, 6.797, 0.234, 0.758, 0.923, 0.968),
    _row("night", 60, "PromptMono (Ours)", "M*", "dT(n)", "ResNet50", 0.172, 1.540, 6.567, 0.233, 0.763, 0.924, 0.972),
)


def _ns(method: str, frames: str, data: str, *values: float) -> PaperRow:
    """A Table 2 row: abs_rel, rmse, a1 for day-clear, night, day-rain (keys ``<condition>/<metric>``)."""
    keys = [f"{c}/{m}" for c in TABLE2_CONDITIONS for m in TABLE2_METRICS]
    return PaperRow(method, frames, data, "ResNet18", dict(zip(keys, values, strict=True)), cap_m=80.0)


# Table 2 "Comparison on nuScenes dataset" (docs/reference/paper.md §4.3), 80 m; the paper's text (§4.3.2)
# says ResNet-18 for every nuScenes row.
TABLE2: tuple[PaperRow, ...] = (
    _ns("Monodepth2", "M*", "d", 0.137, 6.692, 0.850, 0.283, 9.729, 0.518, 0.173, 7.743, 0.776),
    _ns("Monodepth2", "M*", "dnr", 0.148, 6.771, 0.853, 2.333, 32.940, 0.105, 0.411, 9.442, 0.606),
    _ns("RNW", "M*", "dn", 0.287, 9.185, 0.562, 0.333, 10.098, 0.437, 0.295, 9.341, 0.571),
    _ns("PromptMono (Ours)", "M*", "dT(nr)", 0.145, 6.709, 0.835, 0.210, 8.442, 0.690, 0.162, 7.435, 0.787),
    _ns("PackNet-SfM", "M*v", "d", 0.157, 7.230, 0.826, 0.262, 11.063, 0.566, 0.165, 8.288, 0.771),
    _ns("md4all-AD", "M*v", "dT(nr)", 0.152, 6.853, 0.831, 0.219, 9.003, 0.688, 0.160, 7.832, 0.790),
    _ns("md4all-DD", "M*v", "dT(nr)", 0.137, 6.452, 0.846, 0.192, 8.507, 0.711, 0.141, 7.228, 0.810),
    _ns("PromptMono (Ours)", "M*v", "dT(nr)", 0.145, 6.666, 0.846, 0.194, 8.294, 0.707, 0.149, 7.365, 0.802),
)


def _ab(condition: str, method: str, *values: float) -> PaperRow:
    return PaperRow(method, "M", "dT(n)", "ResNet18", dict(zip(ABLATION_METRICS, values, strict=True)), condition,
                    ABLATION_CAP_M)


# Table 3 "Ablation study on the Oxford Robotcar dataset" (docs/reference/paper.md §4.4), 60 m. The paper's
# header misspells sqRel as "aqRel". Baseline = Monodepth2 + md4all's training techniques.
TABLE3: tuple[PaperRow, ...] = (
    _ab("day", "Baseline", 0.116, 0.838, 4.857, 0.170, 0.864),
    _ab("day", "w/ L_sd", 0.111, 0.831, 4.829, 0.166, 0.864),
    _ab("day", "w/ GCPA module", 0.110, 0.785, 4.841, 0.167, 0.869),
    _ab("day", "Full model", 0.111, 0.784, 4.692, 0.161, 0.867),
    _ab("night", "Baseline", 0.229, 2.876, 9.037, 0.280, 0.657),
    _ab("night", "w/ L_sd", 0.218, 2.678, 8.922, 0.271, 0.688),
    _ab("night", "w/ GCPA module", 0.214, 2.636, 8.855, 0.276, 0.690),
    _ab("night", "Full model", 0.209, 2.474, 8.591, 0.265, 0.704),
)

# Table 4 "Improvements in visual prompt learning for depth" (docs/reference/paper.md §4.4), 60 m.
TABLE4: tuple[PaperRow, ...] = (
    _ab("day", "PGM+PIM (PromptIR)", 0.113, 0.831, 4.886, 0.168, 0.863),
    _ab("day", "GCPA (w/o CGPB)", 0.112, 0.787, 4.821, 0.167, 0.871),
    _ab("day", "GCPA", 0.110, 0.785, 4.841, 0.167, 0.869),
    _ab("night", "PGM+PIM (PromptIR)", 0.221, 2.830, 9.051, 0.277, 0.679),
    _ab("night", "GCPA (w/o CGPB)", 0.221, 2.730, 8.924, 0.277, 0.676),
    _ab("night", "GCPA module", 0.214, 2.636, 8.855, 0.276, 0.690),
)
