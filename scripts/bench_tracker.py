"""Benchmark of the monocular tracker: cost per frame against the ORB floor, and trajectory accuracy.

The ORB floor is what any feature-based tracker pays: greyscale conversion, ORB detection and description,
and brute-force Hamming matching against the previous frame (detection alone is printed as well). All are
timed frame by frame on the same pre-rendered frames, interleaved, so load from other processes hits them
alike. Accuracy is the ATE of the tracker's trajectory after Sim(3) alignment (evo), as a percentage of the
ground-truth path length.

    python scripts/bench_tracker.py                 # 320x240, 1000 features, slow motion on map1
    python scripts/bench_tracker.py --step 0.2 --turn-deg 5.4 --frames 50 --straight 10 --start 0.5 6.3 0
                                                    # the env's pace, after a straight initialisation glide
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from sb3_slamirl.envs.world import CameraWorld
from sb3_slamirl.slam import MonocularTracker, TrackerConfig, TrackingState
from sb3_slamirl.slam.evaluation import trajectory_errors


def robot_path(
    start: tuple[float, float, float], n: int, step: float, turn_deg: float, straight: int = 0, period: int = 40
) -> list:
    """Forward motion from ``start``: ``straight`` frames straight ahead, then a heading that swings
    sinusoidally about the start heading.

    :param start: ``(x, y, yaw)`` of the first frame.
    :param n: number of frames.
    :param step: distance travelled per frame, metres.
    :param turn_deg: largest heading change between two frames, degrees.
    :param straight: frames driven straight first, like the env's initialisation glide.
    :param period: period of the swing, frames.
    :return: ``(x, y, yaw)`` of every frame.
    """
    x, y, yaw0 = start
    amplitude = math.radians(turn_deg) * period / (2 * math.pi)
    poses = []
    for i in range(n):
        yaw = yaw0 + amplitude * math.sin(2 * math.pi * max(i - straight, 0) / period)
        poses.append((x, y, yaw))
        x += step * math.cos(yaw)
        y += step * math.sin(yaw)
    return poses


def orb_floor(orb: cv2.ORB, matcher: cv2.BFMatcher, image: np.ndarray, prev: np.ndarray | None) -> np.ndarray:
    """Greyscale, ORB detect-and-compute and cross-checked matching to the previous frame's descriptors.

    :param orb: the detector, configured like the tracker's.
    :param matcher: a Hamming brute-force matcher.
    :param image: RGB frame.
    :param prev: previous frame's descriptors, or None.
    :return: this frame's descriptors.
    """
    _, desc = orb.detectAndCompute(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), None)
    if prev is not None and desc is not None:
        matcher.match(prev, desc)
    return desc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="map1", help="map name")
    parser.add_argument("--start", type=float, nargs=3, default=(1.5, 6.5, 0.0), help="x y yaw of the first frame")
    parser.add_argument("--frames", type=int, default=70)
    parser.add_argument("--step", type=float, default=0.1, help="metres per frame")
    parser.add_argument("--turn-deg", type=float, default=1.0, help="largest heading change per frame")
    parser.add_argument("--straight", type=int, default=0, help="frames driven straight before swinging")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=240)
    parser.add_argument("--features", type=int, default=1000)
    parser.add_argument("--local-ba", action="store_true", help="enable local bundle adjustment")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="OpenCV threads (1: as when envs run in parallel)")
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)

    with CameraWorld(args.map, args.width, args.height) as world:
        poses = robot_path(tuple(args.start), args.frames, args.step, args.turn_deg, args.straight)
        frames = [world.render(*p) for p in poses]
        K = world.camera_matrix
        gt = np.stack([world.camera_pose(*p) for p in poses])

    config = TrackerConfig(local_ba=args.local_ba)
    tracker = MonocularTracker(K, n_features=args.features, config=config, seed=args.seed)
    c = tracker.config
    orb = cv2.ORB_create(
        nfeatures=args.features,
        scaleFactor=c.scale_factor,
        nlevels=c.n_levels,
        edgeThreshold=c.edge_threshold,
        patchSize=c.edge_threshold,
        fastThreshold=c.fast_threshold,
    )
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    orb_floor(orb, matcher, frames[0], None)  # warm-up
    clocks = {"wall": time.perf_counter, "cpu": time.process_time}
    times = {(kind, clock): [] for kind in ("detect", "floor", "track") for clock in clocks}
    states, keyframes = [], 0
    prev = None
    for frame in frames:
        ta = {name: clock() for name, clock in clocks.items()}
        orb.detectAndCompute(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY), None)
        t0 = {name: clock() for name, clock in clocks.items()}
        prev = orb_floor(orb, matcher, frame, prev)
        t1 = {name: clock() for name, clock in clocks.items()}
        result = tracker.track(frame)
        t2 = {name: clock() for name, clock in clocks.items()}
        for name in clocks:
            times["detect", name].append(t0[name] - ta[name])
            times["floor", name].append(t1[name] - t0[name])
            times["track", name].append(t2[name] - t1[name])
        states.append(result.state)
        keyframes += result.is_keyframe
    # from the first tracked frame on: initialisation frames do no map work and would flatter the tracker
    first = next((i for i, s in enumerate(states) if s != TrackingState.NOT_INITIALIZED), len(states))
    print(f"{args.width}x{args.height}, {args.features} features, {len(frames)} frames on {args.map}")
    print("states: " + ", ".join(f"{s.name} {states.count(s)}" for s in TrackingState))
    print(f"keyframes: {keyframes}, map points: {len(tracker.map_points)}")
    # CPU time is what the tracker costs; wall time also counts waiting for a shared CPU
    for clock in ("cpu", "wall"):
        detect, floor, track = (np.array(times[kind, clock][first:]) * 1e3 for kind in ("detect", "floor", "track"))
        if len(floor) == 0:
            break
        for name, q in (("median", 50), ("p95", 95)):
            d, f, t = np.percentile(detect, q), np.percentile(floor, q), np.percentile(track, q)
            print(
                f"{clock:>4} {name:>6}: ORB floor {f:6.2f} ms, tracker {t:6.2f} ms, ratio {t / f:4.2f}"
                f" (ORB detection alone {d:6.2f} ms, ratio {t / d:4.2f})"
            )
    idx, est = tracker.trajectory
    if len(idx) >= 3:
        err = trajectory_errors(idx, est, gt[idx])
        print(
            f"ATE RMSE {err.ate_rmse:.4f} m = {err.ate_percent:.2f} % of {err.path_length:.2f} m "
            f"({err.n_poses} poses), RPE RMSE {err.rpe_rmse:.4f} m/frame"
        )


if __name__ == "__main__":
    main()
