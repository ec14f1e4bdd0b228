#!/usr/bin/env python3
"""The physics step of brickgrasp (Rapier) beside MuJoCo's, on the same arm, in one run.

Both step the bundled KUKA KR 50 R2500 (`assets/kr50_r2500.urdf` for brickgrasp, its MJCF twin
`assets/kr50_r2500.xml` for MuJoCo, which `tests/robot_mjcf.rs` holds to the URDF body by body)
through the sweep of `brickgrasp bench`'s physics figure: every joint at 20 deg/s from the task's
initial angles, reversing each second, with the same dt, on one thread, the brick in the scene.
The two are timed interleaved, `--repeats` times each, and the medians compared.

    pip install mujoco            # MuJoCo from PyPI (measured with 4.1.0)
    cargo build --release
    python benches/mujoco_compare.py [--repeats 5] [--steps 2400] [--json]

What differs, and is said in the output: MuJoCo's solver (Newton, its own iteration count and
tolerance) against Rapier's (PGS, `sim.solver_iterations`); MuJoCo's joints driven by position
actuators with gains scaled by each joint's inertia so they track as Rapier's acceleration-based
motors do (the tracking errors are printed for both); MuJoCo's brick a free body resting on the
floor, brickgrasp's reach world holding it fixed, out of the arm's way.
"""

import argparse
import json
import math
import pathlib
import statistics
import subprocess
import sys
import time
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent


def brickgrasp_config(exe):
    """The resolved default config (`brickgrasp config`), as a dict."""
    out = subprocess.run([exe, "config"], check=True, capture_output=True, text=True).stdout
    return tomllib.loads(out)


def brickgrasp_step_us(exe):
    """One repeat of `brickgrasp bench`'s physics figure: (us per step, median and max
    tracking error in deg)."""
    out = subprocess.run(
        [exe, "bench", "--json", "--repeats", "1", "--skip", "grasp,lay,env,update,render"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    physics = json.loads(out)["physics"]
    return (
        physics["us_per_physics_step"],
        physics["median_tracking_error_deg"],
        physics["max_tracking_error_deg"],
    )


def mujoco_model(cfg):
    """The KR 50 MJCF with a floor, the task's brick as a free body and a position actuator
    on every joint; returns (model, data, joint ranges in rad)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(ROOT / "assets" / "kr50_r2500.xml"))
    spec.option.timestep = cfg["sim"]["dt"]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], name="floor")
    half = [s / 2000.0 for s in cfg["task"]["brick_size_mm"]]
    mass = cfg["grasp"]["brick_density_kg_m3"] * 8 * half[0] * half[1] * half[2]
    brick = spec.worldbody.add_body(name="brick", pos=[1.5, 1.0, half[2]])
    brick.add_freejoint()
    brick.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=half, mass=mass)
    hinges = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
    for j in hinges:
        servo = spec.add_actuator(
            name="servo_" + j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        servo.set_to_position(kp=1.0)  # a position servo; its gains are set below
    model = spec.compile()
    data = mujoco.MjData(model)
    q0 = [math.radians(d) for d in cfg["task"]["initial_joints_deg"]]
    data.qpos[: len(q0)] = q0
    mujoco.mj_forward(model, data)
    # Gains as Rapier's acceleration-based motors: stiffness (1/s^2) times the joint's
    # inertia at the start, half-critical damping.
    import numpy as np

    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    k = cfg["sim"]["motor_stiffness"]
    for i in range(len(hinges)):
        inertia = full[i, i]
        kp = k * inertia
        kv = math.sqrt(k) * inertia
        model.actuator_gainprm[i, 0] = kp
        model.actuator_biasprm[i, 1] = -kp
        model.actuator_biasprm[i, 2] = -kv
    ranges = [tuple(model.jnt_range[i]) for i in range(len(hinges))]
    return model, data, q0, ranges


def mujoco_step_us(cfg, steps):
    """One repeat of the sweep in MuJoCo: (us per step, median and max tracking error)."""
    import mujoco

    model, data, q0, ranges = mujoco_model(cfg)
    target = list(q0)
    step = math.radians(1.0 / 12.0)
    errors = []
    start = time.perf_counter()
    for k in range(steps):
        sign = 1.0 if (k // 240) % 2 == 0 else -1.0
        for i, (lo, hi) in enumerate(ranges):
            target[i] = min(max(target[i] + sign * step, lo), hi)
        data.ctrl[: len(target)] = target
        mujoco.mj_step(model, data)
        if k % 12 == 11:
            errors.extend(abs(math.degrees(data.qpos[i] - target[i])) for i in range(len(target)))
    us = (time.perf_counter() - start) * 1e6 / steps
    return us, statistics.median(errors), max(errors)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--brickgrasp", default=str(ROOT / "target" / "release" / "brickgrasp"))
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--steps", type=int, default=2400, help="physics steps a MuJoCo repeat (brickgrasp's figure steps 2400)")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    try:
        import mujoco
    except ImportError:
        sys.exit("error: MuJoCo is not installed (pip install mujoco)")
    if not pathlib.Path(a.brickgrasp).exists():
        sys.exit(f"error: no brickgrasp binary at {a.brickgrasp} (cargo build --release)")
    cfg = brickgrasp_config(a.brickgrasp)
    ours, theirs = [], []
    for _ in range(max(1, a.repeats)):
        ours.append(brickgrasp_step_us(a.brickgrasp))
        theirs.append(mujoco_step_us(cfg, a.steps))
    med = lambda rows, i: statistics.median(r[i] for r in rows)
    report = {
        "dt_s": cfg["sim"]["dt"],
        "repeats": len(ours),
        "brickgrasp": {
            "engine": "rapier",
            "solver_iterations": cfg["sim"]["solver_iterations"],
            "us_per_step": med(ours, 0),
            "median_tracking_error_deg": med(ours, 1),
            "max_tracking_error_deg": med(ours, 2),
        },
        "mujoco": {
            "version": mujoco.__version__,
            "solver": "Newton, implicitfast integrator",
            "us_per_step": med(theirs, 0),
            "median_tracking_error_deg": med(theirs, 1),
            "max_tracking_error_deg": med(theirs, 2),
        },
    }
    report["ratio"] = report["brickgrasp"]["us_per_step"] / report["mujoco"]["us_per_step"]
    if a.json:
        print(json.dumps(report))
        return
    b, m = report["brickgrasp"], report["mujoco"]
    print(f"physics step of the KR 50 sweep, dt {report['dt_s']:.6f} s, one thread, medians of {report['repeats']} interleaved repeats")
    print(f"  brickgrasp (Rapier, PGS, {b['solver_iterations']} solver iterations): {b['us_per_step']:7.1f} us   tracking median {b['median_tracking_error_deg']:.3f} deg, max {b['max_tracking_error_deg']:.3f} deg")
    print(f"  MuJoCo {m['version']} ({m['solver']}):  {m['us_per_step']:7.1f} us   tracking median {m['median_tracking_error_deg']:.3f} deg, max {m['max_tracking_error_deg']:.3f} deg")
    print(f"  brickgrasp / MuJoCo: {report['ratio']:.2f}x")


if __name__ == "__main__":
    main()
