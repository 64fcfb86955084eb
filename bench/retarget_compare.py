"""dex_retargeting on the synthetic xHand recording that benches/retarget.rs retargets with satdata.

The recording (samples/quest/xhand_right_keypoints.npy) holds 240 frames of human-sized hand keypoints in the
xHand root frame (MANO-21 order, 1 mm noise); xhand_right_keypoints_q.npy the joint angles they were made
from (codebook / xHand SDK order). Both sides retarget the same five wrist-to-fingertip vectors with the
same settings as satdata's retarget/xhand_right.toml: scaling 1.1, Huber delta 0.02, smoothing (normal_delta)
0.004, no low-pass filter, joint limits as bounds, warm start from the previous frame. dex_retargeting loads
the public xHand URDF (../shared/reference/urdf/xhand_right.urdf).

Reports frames per second on one thread and the fingertip-vector error |robot vector - 1.1 * human vector|
(mean, p95, max over all frames and fingertips, mm), computed with dex_retargeting's own forward kinematics,
plus the joint error against the ground truth.

    .venv-bench/bin/python bench/retarget_compare.py [--repeat 3] [--json OUT.json]
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
from dex_retargeting.retargeting_config import RetargetingConfig

ROOT = Path(__file__).resolve().parent.parent
TIPS = [
    "right_hand_thumb_rota_tip",
    "right_hand_index_rota_tip",
    "right_hand_mid_tip",
    "right_hand_ring_tip",
    "right_hand_pinky_tip",
]
HUMAN_TIPS = [4, 8, 12, 16, 20]
WRIST = "right_hand_link"
SCALING = 1.1
# Codebook / xHand SDK joint order of the ground truth.
JOINTS = [
    "right_hand_thumb_bend_joint", "right_hand_thumb_rota_joint1", "right_hand_thumb_rota_joint2",
    "right_hand_index_bend_joint", "right_hand_index_joint1", "right_hand_index_joint2",
    "right_hand_mid_joint1", "right_hand_mid_joint2", "right_hand_ring_joint1", "right_hand_ring_joint2",
    "right_hand_pinky_joint1", "right_hand_pinky_joint2",
]


def build(urdf: Path):
    config = RetargetingConfig.from_dict(
        dict(
            type="vector",
            urdf_path=str(urdf),
            wrist_link_name=WRIST,
            target_origin_link_names=[WRIST] * len(TIPS),
            target_task_link_names=TIPS,
            target_link_human_indices=[[0] * len(TIPS), HUMAN_TIPS],
            scaling_factor=SCALING,
            normal_delta=4e-3,
            huber_delta=0.02,
            low_pass_alpha=-1,  # outside [0, 1]: no filter
        )
    )
    return config.build()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--keypoints", default=ROOT / "samples/quest/xhand_right_keypoints.npy", type=Path)
    ap.add_argument("--truth", default=ROOT / "samples/quest/xhand_right_keypoints_q.npy", type=Path)
    ap.add_argument("--urdf", default=ROOT / "../shared/reference/urdf/xhand_right.urdf", type=Path)
    ap.add_argument("--repeat", type=int, default=3, help="runs over the recording (best rate reported)")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()

    keypoints = np.load(args.keypoints).astype(np.float64)
    truth = np.load(args.truth).astype(np.float64)
    frames = keypoints.shape[0]
    human = keypoints[:, HUMAN_TIPS, :] - keypoints[:, [0], :]  # (T, 5, 3)

    retargeting = build(args.urdf)
    names = retargeting.joint_names
    rates = []
    solutions = None
    optimum = []
    for _ in range(args.repeat):
        retargeting.reset()
        out = np.zeros((frames, len(names)))
        start = time.perf_counter()
        for k in range(frames):
            out[k] = retargeting.retarget(human[k])
        rates.append(frames / (time.perf_counter() - start))
        solutions = out
    # dex_retargeting's own objective value per frame (its value leaves out the smoothing term).
    retargeting.reset()
    for k in range(frames):
        retargeting.retarget(human[k])
        optimum.append(retargeting.optimizer.opt.last_optimum_value())

    robot = retargeting.optimizer.robot
    wrist = robot.get_link_index(WRIST)
    tips = [robot.get_link_index(t) for t in TIPS]
    errors = []
    for k in range(frames):
        robot.compute_forward_kinematics(solutions[k])
        w = robot.get_link_pose(wrist)[:3, 3]
        for i, t in enumerate(tips):
            v = robot.get_link_pose(t)[:3, 3] - w
            errors.append(np.linalg.norm(v - SCALING * human[k, i]) * 1000.0)
    errors = np.array(errors)
    dist = errors.reshape(frames, len(TIPS)) / 1000.0
    delta = 0.02
    smooth_l1 = np.where(dist < delta, 0.5 * dist**2 / delta, dist - 0.5 * delta).mean(axis=1)
    # The full objective adds lambda |q - q_prev|^2 from the second frame on (as satdata reports it).
    steps = np.zeros(frames)
    steps[1:] = 4e-3 * (np.diff(solutions, axis=0) ** 2).sum(axis=1)
    full = smooth_l1 + steps
    order = [names.index(j) for j in JOINTS]
    joint_errors = np.abs(solutions[:, order] - truth).ravel()

    def p95(x):
        s = np.sort(x)
        return float(s[int(np.ceil(0.95 * len(s))) - 1])

    result = {
        "tool": "dex_retargeting 0.5.0 (nlopt SLSQP, pinocchio, torch SmoothL1)",
        "frames": frames,
        "frames_per_second_one_thread": max(rates),
        "fingertip_vector_error_mm": {"mean": float(errors.mean()), "p95": p95(errors), "max": float(errors.max())},
        "joint_error_rad": {"mean": float(joint_errors.mean()), "p95": p95(joint_errors)},
        "objective_data_term_mean": float(smooth_l1.mean()),
        "objective_mean": float(full.mean()),
        "dex_reported_objective_mean": float(np.mean(optimum)),
    }
    print(
        "dex_retargeting xhand_right: {:.0f} frames/s on one thread; fingertip-vector error mean {:.3} mm, "
        "p95 {:.3} mm, max {:.3} mm over {} vectors; joint error vs truth mean {:.4} rad, p95 {:.4} rad; "
        "mean objective {:.4e} (data term {:.4e}; its own value {:.4e})".format(
            result["frames_per_second_one_thread"],
            result["fingertip_vector_error_mm"]["mean"],
            result["fingertip_vector_error_mm"]["p95"],
            result["fingertip_vector_error_mm"]["max"],
            len(errors),
            result["joint_error_rad"]["mean"],
            result["joint_error_rad"]["p95"],
            result["objective_mean"],
            result["objective_data_term_mean"],
            result["dex_reported_objective_mean"],
        )
    )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
