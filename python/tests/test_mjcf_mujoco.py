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
from validation import record

MUJOCO = f"MuJoCo {mujoco.__version__}"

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
    moved, gap = 0.0, 0.0
    for i, j in enumerate(joints):
        q, th = series[f"q_link.{j}"], series[f"q_motor.{j}"]
        moved = max(moved, float(np.max(np.abs(q))))
        assert max_err(mj["q"][i], q) <= 1e-6, (j, max_err(mj["q"][i], q))
        assert max_err(mj["theta"][i], th) <= 1e-6, (j, max_err(mj["theta"][i], th))
        assert max_err(mj["tau_spring"][i], 30.0 * (th - q)) <= 1e-4
        gap = max(gap, max_err(mj["q"][i], q), max_err(mj["theta"][i], th))
    assert moved > 0.5, "the arm must actually move for the comparison to mean anything"
    record(
        id=f"mujoco-appII-open-loop-{coupling}",
        claim=f"`flexarm export mjcf` of the app.II TRLFJ, `{coupling}` coupling, open loop "
        "(τ = 0.3, 0.1 N·m, RK4 1e-4 s), 2 s",
        against="the native model's `flexarm run` (its timeseries.csv)",
        test="python/tests/test_mjcf_mujoco.py test_appII_open_loop_matches",
        gap="max |Δq|, |Δθ|, rad (timeseries.csv holds 11 significant digits: ≈ 5e-11 rad "
        "at 1 rad)",
        measured=gap,
        bound=1e-6,
        measured_on=MUJOCO,
    )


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
    moved, gap = 0.0, 0.0
    for i, j in enumerate(joints):
        q, th = series[f"q_link.{j}"], series[f"q_motor.{j}"]
        moved = max(moved, float(np.max(np.abs(q - q[0]))))
        assert max_err(mj["q"][i], q) <= 1e-6, (j, max_err(mj["q"][i], q))
        assert max_err(mj["theta"][i], th) <= 1e-6, (j, max_err(mj["theta"][i], th))
        gap = max(gap, max_err(mj["q"][i], q), max_err(mj["theta"][i], th))
    assert moved > 0.1
    record(
        id=f"mujoco-puma560-gravity-{coupling}",
        claim=f"`flexarm export mjcf` of the PUMA 560, geared rotors, compliant j1–j3, "
        f"`{coupling}` coupling, open loop under gravity, 1 s",
        against="the native model's `flexarm run` (its timeseries.csv)",
        test="python/tests/test_mjcf_mujoco.py test_puma560_geared_rotors_gravity",
        gap="max |Δq|, |Δθ|, rad (timeseries.csv holds 11 significant digits: ≈ 5e-11 rad "
        "at 1 rad)",
        measured=gap,
        bound=1e-6,
        measured_on=MUJOCO,
    )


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
    record(
        id="mujoco-coulomb-rotor",
        claim="`flexarm export mjcf` of a Coulomb + viscous rotor driven from rest, 1 s "
        "(MuJoCo's frictionloss is a soft constraint)",
        against="the native model's exact set-valued law (`flexarm run`)",
        test="python/tests/test_mjcf_mujoco.py test_coulomb_rotor_against_native_law",
        gap="max |Δq| / travel",
        measured=max_err(q_mj, q) / travel,
        bound=1e-3,
        measured_on=MUJOCO,
    )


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


# ---- flexible links: the chain of rigid segments ----

TFLFJ = ROOT / "urdf" / "tflfj.urdf"


def linearized_hz(m, dofs=None):
    """Natural frequencies (Hz, ascending) of MuJoCo model `m` linearized at its keyframe
    `initial` (at rest): M from mj_fullM, K = −∂(qfrc_passive + qfrc_actuator)/∂qpos by
    central differences of mj_forward (joint stiffness and the spring tendons' actuators),
    over the dof indices `dofs` (all: free; a subset: the others held)."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    mujoco.mj_forward(m, d)
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, mass)
    q0 = d.qpos.copy()
    assert m.nq == m.nv, "hinges only"

    def force(q):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        d.ctrl[:] = 0.0
        mujoco.mj_forward(m, d)
        return d.qfrc_passive + d.qfrc_actuator

    eps = 1e-6
    k = np.zeros((m.nv, m.nv))
    for c in range(m.nv):
        e = np.zeros(m.nv)
        e[c] = eps
        k[:, c] = -(force(q0 + e) - force(q0 - e)) / (2 * eps)
    k = 0.5 * (k + k.T)
    if dofs is not None:
        mass = mass[np.ix_(dofs, dofs)]
        k = k[np.ix_(dofs, dofs)]
    chol = np.linalg.cholesky(mass)
    a = np.linalg.solve(chol, np.linalg.solve(chol, k).T).T
    lam = np.sort(np.linalg.eigvalsh(0.5 * (a + a.T)))
    return np.sqrt(np.maximum(lam, 0.0)) / (2 * np.pi)


def reported_modes(notes, link):
    """(chain Hz, beam Hz) the export report states for flexible link `link`."""
    line = next(s for s in notes.splitlines() if f"flexible link '{link}'" in s)
    pairs = re.findall(r"f\d+ = ([0-9.]+) Hz vs ([0-9.]+) Hz", line)
    assert pairs, line
    return np.array([float(c) for c, _ in pairs]), np.array([float(b) for _, b in pairs])


def cantilever_urdf(tmp):
    """One flexible steel strip (the TFLFJ's link: L = 0.5 m, EI = 3.377 N·m², ρA = 0.4 kg/m)
    on a rigid joint, with a 0.1 kg, 5e-4 kg·m² payload centred on its tip: clamped at the hub,
    its end load is exactly a point mass and a rotary inertia at x = L."""
    p = tmp / "cantilever.urdf"
    p.write_text(
        """<?xml version="1.0"?>
<robot name="cantilever" xmlns:flexarm="urn:flexarm">
  <link name="base"/>
  <link name="beam">
    <inertial><mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
    <flexarm:flexible_link length="0.5" youngs_modulus="202.6e9" density="8000"
                           width="0.025" thickness="0.002" modes="2" shapes="clamped_mass"/>
  </link>
  <link name="payload">
    <inertial><mass value="0.1"/>
      <inertia ixx="2.5e-4" ixy="0" ixz="0" iyy="2.5e-4" iyz="0" izz="5e-4"/></inertial>
  </link>
  <joint name="hub" type="continuous">
    <parent link="base"/><child link="beam"/><axis xyz="0 0 1"/>
    <flexarm:rotor inertia="0.01" gear_ratio="1"/>
  </joint>
  <joint name="mount" type="fixed">
    <origin xyz="0.5 0 0"/><parent link="beam"/><child link="payload"/>
  </joint>
</robot>
"""
    )
    return p


@pytest.mark.parametrize("segments", [None, 4, 14])
def test_segment_chain_clamped_modes_in_mujoco(tmp_path, segments):
    """The exported cantilever, hub held: MuJoCo's own linearization (mj_fullM and the
    joint-stiffness forces of mj_forward) over the bending hinges gives the chain frequencies
    the export report states (to 1e-6: the XML carries the masses, inertias and stiffnesses
    flexarm's eigenproblem assumed), and those are the clamped beam's within the reported
    error, which is ≤ 0.1 % for the first mode by default (measured 0.08 % with 14 segments;
    flexarm refuses counts whose stiffest mode the 1e-4 s step would not integrate stably)."""
    urdf = cantilever_urdf(tmp_path)
    xml = tmp_path / "cantilever.xml"
    extra = [] if segments is None else ["--segments", segments]
    notes = flexarm("export", "mjcf", urdf, "--out", xml, *extra)
    chain, beam = reported_modes(notes, "beam")
    m = mujoco.MjModel.from_xml_path(str(xml))
    bend = [
        m.joint(k).dofadr[0] for k in range(m.njnt) if m.joint(k).name.startswith("beam.bend")
    ]
    if segments is not None:
        assert len(bend) == segments
    mj = linearized_hz(m, bend)[: len(chain)]
    assert np.allclose(mj, chain, rtol=1e-6, atol=1e-4), (mj, chain)
    err = (mj - beam) / beam
    if segments is None:
        assert abs(err[0]) <= 1e-3 + 1e-4, err
    if segments == 14:
        assert abs(err[0]) <= 8e-4, err


def test_tflfj_linearized_arm_matches_flexarm_modes(tmp_path):
    """The whole exported TFLFJ (two segment chains, two compliant joints with rotors, the
    `thesis` coupling as in `flexarm modes`), linearized by MuJoCo at rest: its first elastic
    frequencies agree with flexarm's floating-frame FE arm (`modes.json` arm_fe_hz) to 0.5 %
    and with its assumed-modes arm (arm_hz) to 1 % (the two lowest elastic modes; above them
    the 2-mode assumed-modes model itself departs from the FE arm)."""
    xml = tmp_path / "tflfj.xml"
    flexarm("export", "mjcf", TFLFJ, "--out", xml, "--coupling", "thesis", "--segments", 14)
    out = tmp_path / "modes"
    flexarm("modes", TFLFJ, "--out", out)
    import json

    rep = json.loads((out / "modes.json").read_text())
    m = mujoco.MjModel.from_xml_path(str(xml))
    mj = linearized_hz(m)
    # the free rotations of the whole arm (links and rotors together): ≈ 0
    elastic_mj = mj[mj > 0.1]
    fe = np.array([f for f in rep["arm_fe_hz"] if f > 0.1])
    am = np.array([f for f in rep["arm_hz"] if f > 0.1])
    assert np.all(np.abs(elastic_mj[:2] / fe[:2] - 1) <= 5e-3), (elastic_mj[:4], fe[:4])
    assert np.all(np.abs(elastic_mj[:2] / am[:2] - 1) <= 1e-2), (elastic_mj[:4], am[:4])


def test_tflfj_open_loop_follows_flexarm(tmp_path):
    """TFLFJ (two flexible links on compliant joints, `thesis` coupling, RK4 at 1e-4 s) driven
    open loop by constant motor torques (0.5, 0.1 N·m) from rest for 1 s: MuJoCo's segment
    chains against flexarm's assumed modes (2 clamped-with-end-load modes per link). The two
    are different discretizations of the same beams, so they agree to a tolerance, not to
    round-off: link and motor angles within 1.5 % of the largest link angle (0.84 rad; measured
    0.85 %), the `tip` site within 3 mm of flexarm's deflected tip (measured 1.0 mm), and the
    tip's bending away from the rigid shadow (the links as straight rods, same q; up to 74 mm)
    within 20 % of its largest value (measured 12 %)."""
    sc = write_scenario(
        tmp_path,
        "tflfj_open",
        TFLFJ,
        'tip_link = "payload"\n'
        '[simulation]\ndt = 1e-4\nduration = 1.0\nintegrator = "rk4"\n'
        'rotor_coupling = "thesis"\n'
        '[controller]\nkind = "open_loop"\ntorque = { shoulder = 0.5, elbow = 0.1 }\n',
    )
    series, xml, notes = run_and_export(tmp_path, sc, 1.0)
    assert "chain of" in notes
    joints = joints_of(series)
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
    mujoco.mj_forward(m, d)
    t = series["t"]
    steps = np.rint(t / m.opt.timestep).astype(int)
    q = np.zeros((len(joints), len(t)))
    th = np.zeros_like(q)
    tip = np.zeros((2, len(t)))
    k = 0
    for r, s in enumerate(steps):
        while k < s:
            for j in joints:
                d.actuator(j).ctrl[0] = series[f"tau_motor.{j}"][max(r - 1, 0)]
            mujoco.mj_step(m, d)
            k += 1
        mujoco.mj_forward(m, d)
        for i, j in enumerate(joints):
            q[i, r] = d.sensor(f"q.{j}").data[0]
            th[i, r] = d.sensor(f"theta.{j}").data[0]
        tip[:, r] = d.sensor("tip").data[:2]
    assert all(w.number == 0 for w in d.warning)
    scale = max(float(np.max(np.abs(series[f"q_link.{j}"]))) for j in joints)
    assert scale > 0.5, "the arm must move"
    for i, j in enumerate(joints):
        err_q = max_err(q[i], series[f"q_link.{j}"])
        err_th = max_err(th[i], series[f"q_motor.{j}"])
        assert err_q <= 1.5e-2 * scale, (j, err_q)
        assert err_th <= 1.5e-2 * scale, (j, err_th)
    ftip = np.vstack([series["tip_x"], series["tip_y"]])
    assert float(np.max(np.linalg.norm(tip - ftip, axis=0))) <= 3e-3
    # the bending itself: the deflected tip's offset from the rigid shadow arm's tip
    l1 = l2 = 0.5
    def shadow(qs):
        a1, a2 = qs[0], qs[0] + qs[1]
        return np.vstack([l1 * np.cos(a1) + l2 * np.cos(a2), l1 * np.sin(a1) + l2 * np.sin(a2)])
    bend_f = ftip - shadow(np.vstack([series[f"q_link.{j}"] for j in joints]))
    bend_mj = tip - shadow(q)
    big = float(np.max(np.linalg.norm(bend_f, axis=0)))
    assert big > 1e-3, "the links must bend for the comparison to mean anything"
    assert float(np.max(np.linalg.norm(bend_mj - bend_f, axis=0))) <= 0.2 * big
