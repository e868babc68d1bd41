#!/usr/bin/env python3
"""Bit identity of the C core across a refactor: every output field of every tick, and the
controller struct after each run, byte for byte against a recording made with a reference
build.

    # 0. the reference build in its own folder, e.g. of main:
    git clone -q . /tmp/ref && git -C /tmp/ref checkout -q main
    pip install -q --no-deps --target /tmp/ref_pkg /tmp/ref
    # 1. record with the reference first on the path (--m4 --m4-source /tmp/ref: also M4):
    PYTHONPATH=/tmp/ref_pkg python tools/bit_identity.py record /tmp/ref.npz
    # 2. check the build under test (the installed hgdo; --m4: also M4):
    python tools/bit_identity.py check /tmp/ref.npz

record flies each case closed loop with the reference core (so the inputs are realistic for
its parameters: saturation, clamps, dead zone), keeps the inputs, and replays them through
hgdo_run_batch; check replays the same inputs through the build under test. The cases cover
both presets, every observer, both discretisations, both mixers, all loops at 500 Hz, the
clamp-engaging waypoint flight of tests/test_lockstep.py, the bench streams (bench/*.bin), and
the same inputs with faults spliced in (NaN and out-of-range fields for a hold and for a cut,
attitude mode, the OFF mode), so the fault, hold, cut and recovery paths run too.
The module functions the step calls (the mixers, the attitude law, the reference filter,
the observers) are also called directly on random and edge inputs (signed zeros, a negative
thrust, torques at every scale), beyond what a flight reaches.
With --m4 the fault-spliced cases also run on the emulated Cortex-M4 image of hgdo_step
(tools/emu, the firmware's flags; --m4-source names the source tree to build it from, for the
reference: its checkout), and their outputs are compared byte for byte in the same way.
Exit status 0 when everything is identical, 1 otherwise.
"""
import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
FLIGHT_S = 8.0


def lemniscate_cases():
    from hgdo import Params, sim
    from hgdo.simulation.plant import PlantParams
    paper, cf = PlantParams.paper(), PlantParams.crazyflie()
    cf_kwargs = dict(force_fn=sim.sinusoidal_force(cf.mass), state_rate_hz=100,
                     noise=sim.SensorNoise.crazyflie(), seed=7)
    paper_kwargs = dict(force_fn=sim.sinusoidal_force(paper.mass))
    cases = {}
    for preset, plant, kwargs in (("paper", paper, paper_kwargs), ("crazyflie", cf, cf_kwargs)):
        base = Params.preset(preset)
        for observer in ("hgdo", "off", "ude", "ude_paper", "eso"):
            extra = {} if observer in ("hgdo", "off") else dict(eps1=0.04, eps2=0.04)
            cases[f"{preset}-{observer}"] = (base.replace(observer=observer, **extra), plant,
                                             kwargs)
        cases[f"{preset}-euler"] = (base.replace(discretisation="euler", eps1=0.04, eps2=0.04),
                                    plant, kwargs)
        cases[f"{preset}-plus"] = (base.replace(mixer="plus_paper"), plant, kwargs)
        cases[f"{preset}-500hz"] = (base.replace(outer_rate_hz=500), plant, kwargs)
    # the crazyflie preset without its dhat clamps and motor model, and with no dead zone
    cases["crazyflie-noclamp"] = (Params.preset("crazyflie").replace(
        dhat1_limit_mps2=0.0, dhat2_limit_radps2=0.0, motor_tau_s=0.0,
        motor_thrust_min_n=0.0), cf, cf_kwargs)
    return cases


def with_faults(meas, sps):
    """The inputs with faults spliced in: a short hold, a hold long enough to cut, attitude
    mode, OFF, each followed by valid input (recovery)."""
    meas, sps = meas.copy(), sps.copy()
    n = len(meas)
    meas["gyro_radps"][n // 8: n // 8 + 3, 1] = np.nan            # hold, then resync
    meas["position_m"][n // 4: n // 4 + 80, 0] = 2.0e4            # beyond the limit: cut
    sps["yaw_rad"][3 * n // 8 + 1] = np.inf                         # one bad setpoint
    sps["mode"][n // 2: n // 2 + 300] = 2                           # attitude mode
    sps["eta_rad"][n // 2: n // 2 + 300] = (0.05, -0.03, 0.2)
    sps["thrust_n"][n // 2: n // 2 + 300] = 0.3
    sps["mode"][5 * n // 8: 5 * n // 8 + 20] = 0                    # OFF
    meas["eta_rad"][3 * n // 4 + 5, 2] = -np.inf                    # on an inner tick
    return meas, sps


def all_cases():
    """name -> (params, measurements, setpoints), flown with the hgdo on the path."""
    from hgdo import Params, Setpoint, sim
    from hgdo.simulation.plant import PlantParams
    cases = {}
    for name, (params, plant, kwargs) in lemniscate_cases().items():
        flight = sim.fly(params, plant, FLIGHT_S, sim.lemniscate, record_inputs=True, **kwargs)
        cases[name] = (params, flight.measurements, flight.setpoints)
    # tests/test_lockstep.py's waypoint flight: u_z floor, tilt cone and thrust clamp engage
    waypoints = [(5.0, -4.0, 0.5), (5.0, -4.0, 10.0), (-3.0, 2.0, -8.0), (3.0, 3.0, 6.0),
                 (-4.0, -2.0, -6.0), (0.0, 0.0, 0.5)]

    def clamp_waypoints(t):
        return Setpoint("position", position_m=waypoints[min(int(t // 3.0), 5)])
    params = Params.preset("crazyflie")
    flight = sim.fly(params, PlantParams.crazyflie(), 18.0, clamp_waypoints,
                     start_position=(0.0, 0.0, 0.5), record_inputs=True)
    cases["clamps"] = (params, flight.measurements, flight.setpoints)
    cases["clamps-plus"] = (params.replace(mixer="plus_paper"), flight.measurements,
                            flight.setpoints)
    sys.path.insert(0, str(ROOT / "bench"))
    import make_inputs
    for name in sorted(make_inputs.STREAMS):
        stream = make_inputs.ensure(name)
        meas, sps = (a.copy() for a in make_inputs.read(stream))
        for preset in ("crazyflie", "paper"):
            cases[f"{stream.stem}-{preset}"] = (Params.preset(preset), meas, sps)
    for name in list(cases):
        params, meas, sps = cases[name]
        cases[name + "+faults"] = (params, *with_faults(meas, sps))
    return cases


def replay(params, meas, sps):
    """Outputs of every tick and the controller struct's bytes at the end."""
    from hgdo import Controller
    from hgdo.controller.core import ffi
    ctrl = Controller(params)
    out = ctrl.run_batch(meas, sps, first_tick=1)
    state = np.frombuffer(bytes(ffi.buffer(ctrl._c)), dtype=np.uint8).copy()
    return out, state


def m4_replay(emulator, params, meas, sps):
    """Outputs of every tick of hgdo_step on the emulated Cortex-M4."""
    from hgdo.controller.core import OUTPUT_DTYPE, ffi, params_to_c
    res = emulator.run(bytes(ffi.buffer(params_to_c(params))), meas.tobytes(), sps.tobytes(),
                       len(meas), out_size=OUTPUT_DTYPE.itemsize)
    return np.frombuffer(res.outputs, dtype=OUTPUT_DTYPE).copy()


def m4_emulator(source, build):
    """A unicorn emulator of hgdo_step built from the tree at source into build."""
    sys.path.insert(0, str(ROOT / "tools" / "emu"))
    import emulate
    return emulate.Unicorn(emulate.Image(emulate.build_image(build, source_dir=source)))


def is_m4_case(name):
    return name.endswith("+faults")


def edge_floats(rng, n, scales):
    """n float32 values: random at each scale and sign, with exact +-0 mixed in."""
    v = rng.standard_normal(n) * rng.choice(scales, n)
    v[rng.random(n) < 0.1] = 0.0
    v[rng.random(n) < 0.1] = -0.0
    return v.astype(np.float32)


def module_calls():
    """name -> bytes written by the core's module functions on random and edge inputs."""
    from hgdo import Params
    from hgdo.controller.core import ffi, lib, params_to_c
    rng = np.random.default_rng(12)
    n = 4000
    results = {}
    for preset in ("crazyflie", "paper"):
        for extra in ({}, dict(motor_thrust_min_n=0.0), dict(observer="off")):
            c = ffi.new("hgdo_controller_t *")
            assert lib.hgdo_init(c, params_to_c(Params.preset(preset).replace(**extra))) == 0
            tag = f"{preset}{''.join(f'-{k}' for k in extra)}"
            thrust = edge_floats(rng, n, [0.01, 0.1, 0.3, 1.0])
            torque = edge_floats(rng, 3 * n, [1e-7, 1e-5, 1e-4, 1e-3, 1e-2]).reshape(n, 3)
            motor = ffi.new("float[4]")
            applied = ffi.new("float *")
            wrench = ffi.new("float[3]")
            tau = ffi.new("float[3]")
            for mixer in ("hgdo_mix_x", "hgdo_mix_plus"):
                chunks = []
                for k in range(n):
                    tau[0:3] = torque[k].tolist()
                    flags = getattr(lib, mixer)(c, float(thrust[k]), tau, motor, applied, wrench)
                    chunks.append(np.array([flags], np.uint32).tobytes() +
                                  bytes(ffi.buffer(motor)) + bytes(ffi.buffer(applied)) +
                                  bytes(ffi.buffer(wrench)))
                results[f"{mixer}/{tag}"] = b"".join(chunks)
            # attitude law and reference filter on random states
            vecs = {name: edge_floats(rng, 3 * n, scales).reshape(n, 3) for name, scales in (
                ("eta", [0.1, 1.0, 4.0]), ("eta_dot", [0.1, 1.0, 10.0]), ("ref", [0.1, 1.0, 4.0]),
                ("ref_dot", [0.1, 1.0]), ("ref_ddot", [1.0, 100.0]), ("dhat", [1.0, 100.0]))}
            out = ffi.new("hgdo_output_t *")
            arrays = {name: ffi.new("float[3]") for name in vecs}
            chunks = []
            for k in range(n):
                for name, arr in arrays.items():
                    arr[0:3] = vecs[name][k].tolist()
                lib.hgdo_smc_attitude(c, arrays["eta"], arrays["eta_dot"], arrays["ref"],
                                      arrays["ref_dot"], arrays["ref_ddot"], arrays["dhat"], out)
                chunks.append(bytes(ffi.buffer(out)))
            results[f"hgdo_smc_attitude/{tag}"] = b"".join(chunks)
            f = ffi.new("hgdo_ref_filter_t *")
            value, rate, accel = ffi.new("float[3]"), ffi.new("float[3]"), ffi.new("float[3]")
            chunks = []
            for k in range(n):
                if k % 500 == 0:
                    f.initialised = 0
                arrays["ref"][0:3] = vecs["ref"][k].tolist()
                lib.hgdo_ref_step(f, ffi.addressof(c.derived.ref), arrays["ref"], value, rate,
                                  accel)
                chunks.append(bytes(ffi.buffer(f)) + bytes(ffi.buffer(value)) +
                              bytes(ffi.buffer(rate)) + bytes(ffi.buffer(accel)))
            results[f"hgdo_ref_step/{tag}"] = b"".join(chunks)
            for kind in range(5):  # off, hgdo, ude, ude_paper, eso
                coef = ffi.new("hgdo_observer_coef_t *")
                assert lib.hgdo_observer_coef(coef, kind, 0.04, 0.002, 0) == 0
                o = ffi.new("hgdo_observer_t *")
                lib.hgdo_observer_reset(o)
                chunks = []
                for k in range(n):
                    if k % 700 == 350:
                        lib.hgdo_observer_resync(o)
                    arrays["eta_dot"][0:3] = vecs["eta_dot"][k].tolist()
                    arrays["dhat"][0:3] = vecs["dhat"][k].tolist()
                    lib.hgdo_observer_update(o, coef, arrays["eta_dot"], arrays["dhat"])
                    chunks.append(bytes(ffi.buffer(o)))
                results[f"hgdo_observer_update/{tag}/kind{kind}"] = b"".join(chunks)
    return results


def record(path, m4=None):
    import hgdo
    arrays, names = {}, []
    for name, (params, meas, sps) in all_cases().items():
        out, state = replay(params, meas, sps)
        if m4 is not None and is_m4_case(name):
            arrays[f"{name}/m4out"] = m4_replay(m4, params, meas, sps)
        names.append(name)
        arrays[f"{name}/params"] = np.array(repr(params.__dict__))
        arrays[f"{name}/meas"], arrays[f"{name}/sps"] = meas, sps
        arrays[f"{name}/out"], arrays[f"{name}/state"] = out, state
        print(f"{name:<28s} {len(meas):6d} ticks, {int((out['status'] != 0).sum()):4d} faulted, "
              f"flags seen {np.bitwise_or.reduce(out['event_flags']):#06x}")
    calls = module_calls()
    for name, data in calls.items():
        arrays[f"call:{name}"] = np.frombuffer(data, np.uint8)
    np.savez_compressed(path, names=np.array(names), calls=np.array(sorted(calls)), **arrays)
    print(f"recorded {len(names)} cases with {hgdo.__file__} into {path}")


def different_fields(out, want):
    """{field: first differing tick (1-based)} over the fields whose bytes differ."""
    diffs = {}
    for field in want.dtype.names:
        if out[field].tobytes() != want[field].tobytes():
            rows = out[field].view(np.uint8).reshape(len(out), -1) != \
                want[field].view(np.uint8).reshape(len(want), -1)
            diffs[field] = int(np.nonzero(rows.any(1))[0][0]) + 1
    return diffs


def check(path, m4=None):
    import hgdo
    from hgdo import Params
    ref = np.load(path, allow_pickle=False)
    bad = ticks = m4_cases = m4_bad = m4_ticks = 0
    for name in ref["names"]:
        params_text = str(ref[f"{name}/params"])
        params = Params(**eval(params_text, {"__builtins__": {}}))  # our own repr of a dict
        meas, sps = ref[f"{name}/meas"], ref[f"{name}/sps"]
        out, state = replay(params, meas, sps)
        ticks += len(out)
        diffs = different_fields(out, ref[f"{name}/out"])
        same_state = state.tobytes() == ref[f"{name}/state"].tobytes()
        if diffs or not same_state:
            bad += 1
            print(f"{name}: DIFFERENT fields (first tick) {diffs}, "
                  f"final state {'same' if same_state else 'different'}")
        if m4 is not None and f"{name}/m4out" in ref.files:
            m4_cases += 1
            m4_ticks += len(meas)
            m4_diffs = different_fields(m4_replay(m4, params, meas, sps), ref[f"{name}/m4out"])
            if m4_diffs:
                m4_bad += 1
                print(f"{name} on the Cortex-M4: DIFFERENT fields (first tick) {m4_diffs}")
    calls = module_calls()
    calls_bad = [name for name in ref["calls"]
                 if calls[name] != ref[f"call:{name}"].tobytes()]
    for name in calls_bad:
        print(f"{name}: DIFFERENT on direct calls")
    print(f"module functions on random and edge inputs: {len(ref['calls']) - len(calls_bad)} "
          f"of {len(ref['calls'])} call series bit-identical")
    total = len(ref["names"])
    print(f"{hgdo.__file__}: {total - bad} of {total} cases bit-identical "
          f"({ticks} ticks, every output field and the final controller struct)")
    if m4 is not None:
        print(f"emulated Cortex-M4 hgdo_step: {m4_cases - m4_bad} of {m4_cases} cases "
              f"bit-identical ({m4_ticks} ticks, every output field)")
    return 0 if bad == 0 and m4_bad == 0 and not calls_bad else 1


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mode", choices=("record", "check"))
    parser.add_argument("path")
    parser.add_argument("--m4", action="store_true",
                        help="also compare hgdo_step on the emulated Cortex-M4")
    parser.add_argument("--m4-source", type=pathlib.Path, default=ROOT,
                        help="source tree of the Cortex-M4 image (default: this one)")
    parser.add_argument("--m4-build", type=pathlib.Path, default=None,
                        help="its build folder (default: build-bitid under the source tree)")
    args = parser.parse_args(argv)
    m4 = None
    if args.m4:
        m4 = m4_emulator(args.m4_source.resolve(),
                         (args.m4_build or args.m4_source / "build-bitid").resolve())
    if args.mode == "record":
        record(args.path, m4)
        return 0
    return check(args.path, m4)


if __name__ == "__main__":
    sys.exit(main())
