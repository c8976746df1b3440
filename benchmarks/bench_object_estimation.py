"""Benchmark of the object state estimator (`cosam_core.object_estimation`); prints figures.

The synthetic §5 lift of tests/core/test_object_estimation.py (1 s at T0 = 2 ms, contacts
σ 0.5 mm / 0.02 rad, camera σ 2 mm / 1°, a frame captured every sample) run through
`ObjectStateEstimator.step` with the frames arriving 0, 5 and 25 samples (0, 10, 50 ms) after
their capture, history_length as given. CPU time of the calling thread (time.thread_time) a
sample, and the time of a 6×6 matrix product in the same process, a yardstick of how loaded
the machine is.

Run: source /tmp/devenv.sh; python benchmarks/bench_object_estimation.py [--history N]
     [--samples N] [--latency L ...]
"""

import argparse
import dataclasses
import pathlib
import sys
import time

import numpy as np

sys.path[:0] = [
    str(pathlib.Path(__file__).resolve().parents[1] / p) for p in ('tests/core', 'tests')
]

import test_object_estimation as synthetic  # noqa: E402

from cosam_core.object_estimation import (  # noqa: E402
    CameraFrame,
    ObjectStateEstimator,
    PoseEstimate,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--history', type=int, default=30, help='history_length [samples]')
    parser.add_argument('--samples', type=int, default=500, help='samples timed per latency')
    parser.add_argument('--latency', type=int, nargs='+', default=[0, 5, 25], help='[samples]')
    args = parser.parse_args()
    config = dataclasses.replace(synthetic.NOISY, history_length=args.history)
    rng = np.random.default_rng(1)
    path = synthetic.section5_lift(1.0, config.sample_period)
    contacts = [synthetic.noisy_contacts(rng, truth, config) for truth in path]
    sigma = synthetic.camera_sigma(config)
    frames = [
        CameraFrame(k, synthetic.noisy_pose(rng, truth.T_world_object, sigma))
        for k, truth in enumerate(path)
    ]
    prior = PoseEstimate(path[0].T_world_object, np.diag(synthetic.PRIOR_SIGMA**2))
    a, b = rng.normal(size=(6, 6)), rng.normal(size=(6, 6))
    start = time.thread_time()
    for _ in range(20000):
        a @ b
    matmul = (time.thread_time() - start) / 20000
    print(f'history_length {args.history}; a 6x6 matrix product: {matmul * 1e6:.2f} us')
    samples = min(args.samples, len(path))
    for latency in args.latency:
        estimator = ObjectStateEstimator(synthetic.BALL, config, prior)
        start = time.thread_time()
        for k in range(samples):
            estimator.step(
                k, path[k].tips, contacts[k], frames[k - latency] if k >= latency else None
            )
        per_sample = (time.thread_time() - start) / samples
        print(
            f'latency {latency:3d} samples: {per_sample * 1e3:.3f} ms CPU a sample '
            f'({per_sample / matmul:.0f} matrix products)'
        )


if __name__ == '__main__':
    main()
