"""Monte Carlo robustness study of the swarm controller from numpy arrays.

Draws N plants (seeded): the elbow's true friction scaled by U(0.7, 1.3) and the shoulder
joint stiffness of the true plant scaled by N(1, 0.1), runs one closed-loop rollout per plant
with flexarm.batch (all cores, GIL released) and saves a figure of the tip error (m) against
the friction scale, with its histogram.

    python python/examples/mc_robust.py [--samples 24] [--duration 0.5] [--out out/mc_robust.png]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=24, help="plants drawn (default 24)")
    ap.add_argument("--duration", type=float, default=0.5, help="simulated time per rollout, s")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", type=Path, default=Path("out/mc_robust.png"), help="figure (PNG)")
    a = ap.parse_args()

    sc = flexarm.Scenario.load(ROOT / "scenarios" / "trlfj_swarm.toml",
                               overrides={"simulation.duration": a.duration})
    stiffness = "plant.robot.joints.shoulder.stiffness"
    k0 = flexarm.Scenario.load(ROOT / "scenarios" / "trlfj_swarm.toml").parameters
    assert stiffness in k0, f"{stiffness} is not a parameter of this scenario"
    rng = np.random.default_rng(a.seed)
    friction_scale = rng.uniform(0.7, 1.3, a.samples)
    k_scale = rng.normal(1.0, 0.1, a.samples)
    k_nominal = 10.30  # N·m/rad, the shoulder stiffness of urdf/trlfj.urdf
    out = flexarm.batch(sc, {
        "plant.true_friction.elbow.scale": friction_scale,
        stiffness: k_nominal * k_scale,
    })
    err = out["tip.max_err_m"]
    stable = out["stable"]
    print(f"{a.samples} plants, {stable.sum()} stable; tip max error: "
          f"mean {np.nanmean(err):.4e} m, worst {np.nanmax(err):.4e} m")

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    sc_ = ax1.scatter(friction_scale, err * 1e3, c=k_scale, cmap="viridis")
    ax1.set_xlabel("elbow friction scale (-)")
    ax1.set_ylabel("tip max error (mm)")
    fig.colorbar(sc_, ax=ax1, label="shoulder stiffness scale (-)")
    ax2.hist(err[stable] * 1e3, bins=max(5, a.samples // 4))
    ax2.set_xlabel("tip max error (mm)")
    ax2.set_ylabel("plants")
    fig.suptitle(f"trlfj swarm controller: {a.samples} Monte Carlo plants, {a.duration} s")
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=100)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
