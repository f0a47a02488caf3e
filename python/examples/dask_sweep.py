"""The Monte Carlo batch of mc_robust.py spread over a dask.distributed LocalCluster: the way
a study moves from one machine to a cluster (replace LocalCluster by the cluster's Client).

Each task loads the scenario in its worker process and runs flexarm.batch on its chunk of
the parameter arrays; the chunks are joined in order and checked against the same batch
run locally (identical numbers: the rollouts are deterministic).

    python python/examples/dask_sweep.py [--samples 16] [--chunks 4] [--workers 2]
"""

import argparse
from pathlib import Path

import numpy as np
from dask.distributed import Client, LocalCluster

import flexarm

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(ROOT / "scenarios" / "trlfj_swarm.toml")


def run_chunk(overrides: dict, params: dict) -> dict:
    """One task: flexarm.batch of a chunk (Scenario objects stay in the process that made
    them; tasks send the file name and the overrides)."""
    sc = flexarm.Scenario.load(SCENARIO, overrides=overrides)
    return flexarm.batch(sc, params, backend="cpu", threads=1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--chunks", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=0.3, help="simulated time, s")
    a = ap.parse_args()

    rng = np.random.default_rng(7)
    params = {
        "plant.true_friction.elbow.scale": rng.uniform(0.7, 1.3, a.samples),
        "controller.alpha": rng.uniform(10.0, 60.0, a.samples),
    }
    overrides = {"simulation.duration": a.duration}
    bounds = np.linspace(0, a.samples, a.chunks + 1).astype(int)
    with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        futures = [
            client.submit(run_chunk, overrides, {k: v[lo:hi] for k, v in params.items()})
            for lo, hi in zip(bounds[:-1], bounds[1:]) if hi > lo
        ]
        parts = client.gather(futures)
    joined = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    local = flexarm.batch(flexarm.Scenario.load(SCENARIO, overrides=overrides), params,
                          backend="cpu")
    for k, v in local.items():
        same = np.array_equal(v, joined[k], equal_nan=v.dtype.kind == "f")
        assert same, f"{k}: the cluster's result differs from the local batch"
    err = joined["tip.max_err_m"]
    print(f"{a.samples} rollouts in {len(parts)} dask tasks on {a.workers} workers: "
          f"tip max error mean {np.nanmean(err):.4e} m, worst {np.nanmax(err):.4e} m; "
          "identical to the local batch")


if __name__ == "__main__":
    main()
