"""flexarm's MJCF export run in MuJoCo against flexarm's own runs.

Every test calls the built CLI (``FLEXARM_BIN``, default ``target/release/flexarm``): it runs a
scenario with ``flexarm run``, exports the same scenario with ``flexarm export mjcf`` and
integrates the export in MuJoCo with the recorded link-side motor torques as ``ctrl``.

MuJoCo computes ``sensordata`` inside ``mj_step`` *before* integrating, so after each step
the sensors are refreshed with ``mj_forward`` before comparing sample by sample.

Run with ``scripts/test_mujoco.sh``.
"""

import csv
import os
import pathlib
import re
import subprocess

import mujoco
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
BIN = os.environ.get("FLEXARM_BIN", str(ROOT / "target" / "release" / "flexarm"))


def flexarm(*args):
    """Runs the CLI, returns stdout; fails the test with its stderr on a non-zero status."""
    r = subprocess.run([BIN, *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, f"flexarm {' '.join(map(str, args))}:\n{r.stdout}\n{r.stderr}"
    return r.stdout


def read_series(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = {k: np.array([float(r[k]) if r[k] else np.nan for r in rows]) for k in rows[0]}
    return cols


def run_and_export(tmp, scenario, duration):
    out = tmp / "run"
    flexarm("run", scenario, "--out", out, "--quiet", "--duration", duration)
    xml = tmp / "model.xml"
    notes = flexarm("export", "mjcf", scenario, "--out", xml)
    return read_series(out / "timeseries.csv"), xml, notes


def simulate(xml, series, joints):
    """Integrates the export from keyframe `initial` with ctrl = flexarm's recorded τ (held
    between recorded rows, which is exact for the constant open-loop torques used here);
    returns q, θ, τ_spring at the recorded times."""
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    mujoco.mj_forward(m, d)
    dt = m.opt.timestep
    t = series["t"]
    steps = np.rint(t / dt).astype(int)
    out = {k: np.zeros((len(joints), len(t))) for k in ("q", "theta", "tau_spring")}

    def sample(r):
        for i, j in enumerate(joints):
            out["q"][i, r] = d.sensor(f"q.{j}").data[0]
            out["theta"][i, r] = d.sensor(f"theta.{j}").data[0]
            try:
                out["tau_spring"][i, r] = d.sensor(f"tau_spring.{j}").data[0]
            except KeyError:
                out["tau_spring"][i, r] = np.nan

    k = 0
    for r, s in enumerate(steps):
        while k < s:
            for j in joints:
                d.actuator(j).ctrl[0] = series[f"tau_motor.{j}"][r - 1 if r > 0 else 0]
            mujoco.mj_step(m, d)
            k += 1
        mujoco.mj_forward(m, d)
        sample(r)
    assert all(w.number == 0 for w in d.warning), "MuJoCo warned while stepping"
    return out, m


def joints_of(series):
    return [c[len("q_link."):] for c in series if c.startswith("q_link.")]


def write_scenario(tmp, name, robot, body):
    p = tmp / f"{name}.toml"
    p.write_text(f'name = "{name}"\nrobot = "{robot}"\n{body}')
    return p


def max_err(a, b):
    return float(np.max(np.abs(a - b)))


APPII = ROOT / "urdf" / "trlfj_appII.urdf"


@pytest.mark.parametrize("coupling", ["full", "reduced"])
def test_appII_open_loop_matches(tmp_path, coupling):
    """App.II TRLFJ open loop (τ = 0.3, 0.1 N·m, RK4 at 1e-4 s), 2 s: the same q and θ to
    ≤ 1e-6 rad in both couplings, and the spring torque to ≤ 1e-4 N·m."""
    if coupling == "full":
        sc = ROOT / "scenarios" / "trlfj_appII_open_loop.toml"
    else:
        text = (ROOT / "scenarios" / "trlfj_appII_open_loop.toml").read_text()
        text = text.replace('rotor_coupling = "full"', 'rotor_coupling = "reduced"')
        text = text.replace('"../urdf/trlfj_appII.urdf"', f'"{APPII}"')
        sc = tmp_path / "appII_reduced.toml"
        sc.write_text(text)
    series, xml, _ = run_and_export(tmp_path, sc, 2.0)
    joints = joints_of(series)
    mj, _ = simulate(xml, series, joints)
    moved = 0.0
    for i, j in enumerate(joints):
        q, th = series[f"q_link.{j}"], series[f"q_motor.{j}"]
        moved = max(moved, float(np.max(np.abs(q))))
        assert max_err(mj["q"][i], q) <= 1e-6, (j, max_err(mj["q"][i], q))
        assert max_err(mj["theta"][i], th) <= 1e-6, (j, max_err(mj["theta"][i], th))
        assert max_err(mj["tau_spring"][i], 30.0 * (th - q)) <= 1e-4
    assert moved > 0.5, "the arm must actually move for the comparison to mean anything"


def puma_rigid_variant(tmp):
    """The PUMA 560 of urdf/ without its LuGre friction (geared rotors and harmonic-drive
    compliance kept): j1–j3 compliant, j4–j6 rigid with rotors."""
    text = (ROOT / "urdf" / "puma560_flex.urdf").read_text()
    text = re.sub(r"\s*<flexarm:friction[^>]*/>", "", text)
    p = tmp / "puma560_nofriction.urdf"
    p.write_text(text)
    return p


@pytest.mark.parametrize("coupling", ["full", "reduced"])
def test_puma560_geared_rotors_gravity(tmp_path, coupling):
    """PUMA 560, geared rotors (N = 54–108), compliant j1–j3 and rigid j4–j6, open loop under
    gravity for 1 s: the same q and θ to ≤ 1e-6 rad in both couplings (the full coupling's
    rotor–carrier and gyroscopic terms included)."""
    urdf = puma_rigid_variant(tmp_path)
    sc = write_scenario(
        tmp_path,
        f"puma_{coupling}",
        urdf,
        'gravity = [0.0, 0.0, -9.81]\ntip_link = "tool"\n'
        f'[simulation]\ndt = 1e-4\nduration = 1.0\nintegrator = "rk4"\n'
        f'rotor_coupling = "{coupling}"\n'
        "[plant]\nurdf_effort_limits = false\n"
        "[initial]\nq_link = { j2 = 0.3, j3 = -0.2, j5 = 0.4 }\n"
        "v_link = { j1 = 0.5, j4 = 1.0, j6 = -1.0 }\n"
        '[controller]\nkind = "open_loop"\n'
        "torque = { j1 = 20.0, j2 = 40.0, j3 = 10.0, j4 = 1.0, j5 = -1.0, j6 = 0.5 }\n",
    )
    series, xml, notes = run_and_export(tmp_path, sc, 1.0)
    joints = joints_of(series)
    mj, _ = simulate(xml, series, joints)
    assert "could not be taken off" not in notes, notes
    moved = 0.0
    for i, j in enumerate(joints):
        q, th = series[f"q_link.{j}"], series[f"q_motor.{j}"]
        moved = max(moved, float(np.max(np.abs(q - q[0]))))
        assert max_err(mj["q"][i], q) <= 1e-6, (j, max_err(mj["q"][i], q))
        assert max_err(mj["theta"][i], th) <= 1e-6, (j, max_err(mj["theta"][i], th))
    assert moved > 0.1


def single_rotor_urdf(tmp, friction):
    """One rigid revolute joint about z carrying a bar (I = 0.01 kg·m² about the axis) and a
    rotor J = 0.002 kg·m², with the given <flexarm:friction> element."""
    p = tmp / "rotor.urdf"
    p.write_text(
        f"""<?xml version="1.0"?>
<robot name="rotor" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="bar">
    <inertial><origin xyz="0 0 0"/><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j" type="continuous">
    <parent link="base"/><child link="bar"/><axis xyz="0 0 1"/>
    <flexarm:rotor inertia="0.002" gear_ratio="1"/>
    {friction}
  </joint>
</robot>
"""
    )
    return p


def rotor_case(tmp, friction, tau, duration=1.0):
    urdf = single_rotor_urdf(tmp, friction)
    sc = write_scenario(
        tmp,
        "rotor",
        urdf,
        f'[simulation]\ndt = 1e-4\nduration = {duration}\nintegrator = "rk4"\n'
        f'[controller]\nkind = "open_loop"\ntorque = {{ j = {tau} }}\n',
    )
    series, xml, notes = run_and_export(tmp, sc, duration)
    mj, _ = simulate(xml, series, ["j"])
    return series, mj["q"][0], notes


def test_coulomb_rotor_against_native_law(tmp_path):
    """Coulomb + viscous rotor (τ_c = 0.05 N·m, c = 0.01 N·m·s/rad) driven by 0.15 N·m from
    rest. Sliding, both follow I_tot ω̇ = τ − τ_c − c ω. The difference is MuJoCo's frictionloss
    being a soft constraint: it lets the joint start before the full τ_c acts, a fixed lead
    set by solreffriction, ≤ 1e-3 of the travel; the native law is the exact set-valued one."""
    fr = '<flexarm:friction model="coulomb_viscous" coulomb="0.05" viscous="0.01"/>'
    series, q_mj, notes = rotor_case(tmp_path, fr, 0.15)
    assert "soft constraint" in notes
    t, q = series["t"], series["q_link.j"]
    i_tot, tc, c, tau = 0.012, 0.05, 0.01, 0.15
    w_inf = (tau - tc) / c
    tc_ = i_tot / c
    exact = w_inf * (t - tc_ * (1.0 - np.exp(-t / tc_)))
    # flexarm's implicit friction stage is first order in h: within h·ω_∞ of the closed form.
    h = t[1] - t[0]
    assert max_err(q, exact) <= h * w_inf
    # MuJoCo: the same motion up to its soft-constraint lead.
    travel = float(np.max(np.abs(q)))
    assert travel > 1.0
    assert max_err(q_mj, q) <= 1e-3 * travel, max_err(q_mj, q)


def test_coulomb_rotor_stuck_below_breakaway(tmp_path):
    """0.03 N·m < τ_c = 0.05 N·m: flexarm's rotor stays exactly at rest; MuJoCo's soft
    frictionloss creeps. The creep over 1 s stays below 1 % of what the free rotor would travel
    (½ τ / I t² = 1.25 rad)."""
    fr = '<flexarm:friction model="coulomb_viscous" coulomb="0.05" viscous="0.0"/>'
    series, q_mj, _ = rotor_case(tmp_path, fr, 0.03)
    assert float(np.max(np.abs(series["q_link.j"]))) == 0.0
    free = 0.5 * 0.03 / 0.012 * 1.0**2
    assert float(np.max(np.abs(q_mj))) <= 1e-2 * free


def test_lugre_rotor_against_native_law(tmp_path):
    """LuGre rotor (stiction 0.08, Coulomb 0.05 N·m, Stribeck 0.1 rad/s, viscous 0.01) exported
    as its Coulomb + viscous levels. Once sliding well above the Stribeck velocity both laws
    give τ_c + c ω, so the velocities agree to within the momentum the stiction peak and the
    bristles took during breakaway; the positions differ by a bounded lag. Bound: the extra
    impulse of the stiction peak over the breakaway, (τ_s − τ_c) · t_breakaway, over I_tot."""
    fr = (
        '<flexarm:friction model="lugre" stiction="0.08" coulomb="0.05" '
        'stribeck_velocity="0.1" viscous="0.01"/>'
    )
    series, q_mj, notes = rotor_case(tmp_path, fr, 0.15)
    assert "LuGre friction exported as Coulomb" in notes
    t, q, v = series["t"], series["q_link.j"], series["v_link.j"]
    dt = t[1] - t[0]
    v_mj = np.gradient(q_mj, dt)
    late = t > 0.5
    assert float(np.min(np.abs(v[late]))) > 10 * 0.1, "sliding well above the Stribeck velocity"
    # breakaway time of the native run: until the rotor passes the Stribeck velocity
    t_b = float(t[np.argmax(np.abs(v) > 0.1)])
    dv_bound = (0.08 - 0.05) * max(t_b, dt) / 0.012 + 1e-3
    assert float(np.max(np.abs(v_mj[late] - v[late]))) <= dv_bound
    assert max_err(q_mj, q) <= dv_bound * float(t[-1])


@pytest.mark.parametrize(
    "urdf", sorted((ROOT / "urdf").glob("*.urdf")), ids=lambda p: p.name
)
@pytest.mark.parametrize("coupling", ["full", "reduced"])
def test_shipped_robot_loads_without_warnings(tmp_path, urdf, coupling):
    """Each shipped robot's export compiles, and 200 steps at rest under zero ctrl raise no
    MuJoCo warning and stay finite; the names follow the URDF joints."""
    xml = tmp_path / f"{urdf.stem}.xml"
    flexarm("export", "mjcf", urdf, "--out", xml, "--coupling", coupling)
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    for _ in range(200):
        mujoco.mj_step(m, d)
    assert all(w.number == 0 for w in d.warning)
    assert np.all(np.isfinite(d.qpos))
    text = urdf.read_text()
    movable = re.findall(r'<joint name="([^"]+)" type="(?:revolute|continuous|prismatic)"', text)
    for j in movable:
        assert m.actuator(j).id >= 0
        m.sensor(f"q.{j}")
        m.sensor(f"theta.{j}")


def test_export_refuses_to_overwrite(tmp_path):
    xml = tmp_path / "x.xml"
    xml.write_text("mine")
    r = subprocess.run(
        [BIN, "export", "mjcf", str(APPII), "--out", str(xml)], capture_output=True, text=True
    )
    assert r.returncode != 0 and "--force" in r.stderr
    assert xml.read_text() == "mine"
    flexarm("export", "mjcf", APPII, "--out", xml, "--force")
    assert "<mujoco" in xml.read_text()
