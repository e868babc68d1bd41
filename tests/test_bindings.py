"""The cffi bindings: layout checks, the Params object, exceptions, batch vs single steps."""
import dataclasses
import math

import numpy as np
import pytest

import hgdo
from hgdo.controller import core


def test_layout_matches_the_compiled_core():
    core.check_layout()  # the real library: must pass
    for cname, dtype in (("hgdo_output_t", hgdo.OUTPUT_DTYPE),
                         ("hgdo_measurement_t", hgdo.MEASUREMENT_DTYPE),
                         ("hgdo_setpoint_t", hgdo.SETPOINT_DTYPE)):
        assert dtype.itemsize == core.ffi.sizeof(cname)
        for name, fld in core.ffi.typeof(cname).fields:
            assert dtype.fields[name][1] == fld.offset, (cname, name)


def test_layout_mismatch_raises_instead_of_corrupting():
    size = core.ffi.sizeof("hgdo_output_t")
    with pytest.raises(ImportError, match=r"sizeof\(hgdo_output_t\): library"):
        core.check_layout(library_sizes={"hgdo_output_t": size + 4})
    with pytest.raises(ImportError, match="layout version"):
        core.check_layout(library_version=core.lib.HGDO_LAYOUT_VERSION + 1)


def test_presets_round_trip_through_c():
    for name in ("paper", "crazyflie"):
        p = hgdo.Params.preset(name)
        hgdo.validate(p)
        assert core.params_from_c(core.params_to_c(p)) == p
    paper = hgdo.Params.preset("paper")
    # Table 1 with the signs resolved (SPEC 7): all gains positive
    assert paper.k1 == (5.2608, 5.0176, 5.4351)
    assert paper.gain_l2 == (4.0284, 6.8274, 0.9457)
    assert paper.eps1 == paper.eps2 == 0.01
    with pytest.raises(hgdo.ParamError, match="preset"):
        hgdo.Params.preset("nope")


@pytest.mark.parametrize("change, field", [
    (dict(eps1=0.0), "eps1"),
    (dict(eps2=-0.01), "eps2"),
    (dict(mass_kg=-0.028), "mass_kg"),
    (dict(inertia_kgm2=(1e-5, 0.0, 1e-5)), "inertia_kgm2"),
    (dict(mu1=(1.0, float("nan"), 1.0)), "mu1"),
    (dict(outer_rate_hz=0), "outer_rate_hz"),     # dt <= 0
    (dict(inner_rate_hz=-500), "inner_rate_hz"),  # dt <= 0
    (dict(observer="magic"), "observer"),
    (dict(mixer="h"), "mixer"),
    (dict(k1=(1.0, 2.0)), "k1"),
    (dict(tick_rate_hz=2.5), "tick_rate_hz"),
])
def test_invalid_params_raise_with_the_field_name(change, field):
    bad = hgdo.Params.preset("paper").replace(**change)
    with pytest.raises(hgdo.ParamError) as info:
        hgdo.Controller(bad)
    assert info.value.field == field
    assert str(info.value).startswith(field + ": ")


def test_unknown_param_name_and_failed_update_keep_the_old_params():
    ctrl = hgdo.Controller(hgdo.Params.preset("paper"))
    with pytest.raises(hgdo.ParamError, match="no such parameter"):
        ctrl.params.replace(epsilon=1.0)
    with pytest.raises(hgdo.ParamError, match="eps1"):
        ctrl.set_params(ctrl.params.replace(eps1=-1.0))
    assert ctrl.params.eps1 == 0.01


def test_nan_in_every_input_field_raises_and_output_stays_safe():
    meas_fields = [f.name for f in dataclasses.fields(hgdo.Measurement)]
    sp_fields = [f.name for f in dataclasses.fields(hgdo.Setpoint) if f.name != "mode"]
    for which, names in (("measurement", meas_fields), ("setpoint", sp_fields)):
        for name in names:
            for bad in (math.nan, math.inf, -math.inf):
                ctrl = hgdo.Controller(hgdo.Params.preset("crazyflie"))
                meas, sp = hgdo.Measurement(position_m=(0, 0, 0.45)), hgdo.Setpoint.hover()
                for tick in range(1, 20):
                    good = ctrl.step(meas, sp, tick)
                target = meas if which == "measurement" else sp
                value = getattr(target, name)
                poisoned = bad if np.ndim(value) == 0 else (value[0], bad, value[2])
                setattr(target, name, poisoned)
                with pytest.raises(hgdo.InputError, match=rf"{which}\.{name}") as info:
                    ctrl.step(meas, sp, 20)  # an outer tick: it reads every field
                out = info.value.output
                assert out.status == core.lib.HGDO_ERR_INPUT
                # the last valid command is held: finite, in [0, 1], nothing new reaches it
                np.testing.assert_array_equal(out.motor, good.motor)
                assert np.all(np.isfinite(out.motor))


def test_a_bad_field_the_tick_does_not_read_raises_but_changes_nothing():
    # a steady position-mode tick reads only the mode (no loop due) or the attitude (inner
    # only): the core holds or flies on, and Python still names the caller's bad field
    ctrl = hgdo.Controller(hgdo.Params.preset("crazyflie"))
    meas, sp = hgdo.Measurement(position_m=(0, 0, 0.45)), hgdo.Setpoint.hover()
    for tick in range(1, 21):
        ctrl.step(meas, sp, tick)
    state = bytes(core.ffi.buffer(ctrl._c))
    bad = hgdo.Measurement(position_m=(math.nan, 0, 0.45))
    with pytest.raises(hgdo.InputError, match="not read on this tick") as info:
        ctrl.step(bad, sp, 21)
    assert info.value.field == "measurement.position_m[0]"
    assert info.value.output.status == core.lib.HGDO_OK
    assert bytes(core.ffi.buffer(ctrl._c)) == state    # nothing was read, nothing changed
    for tick in range(22, 30):                            # inner ticks read eta and gyro only
        with pytest.raises(hgdo.InputError, match="not read on this tick"):
            ctrl.step(bad, sp, tick)
    with pytest.raises(hgdo.InputError, match="rejected its input") as info:
        ctrl.step(bad, sp, 30)                            # the outer tick reads it: a fault
    assert info.value.output.status == core.lib.HGDO_ERR_INPUT
    assert np.all(np.isfinite(core.ffi.unpack(ctrl._c.last_motor, 4)))


def test_input_error_names_a_finite_out_of_range_field():
    # issue 9, defect 9: finite values beyond the core's plausibility limits are named too
    ctrl = hgdo.Controller(hgdo.Params.preset("crazyflie"))
    with pytest.raises(hgdo.InputError) as info:
        ctrl.step(hgdo.Measurement(position_m=(1e30, 0, 0)), hgdo.Setpoint.hover(), 1)
    assert info.value.field == "measurement.position_m[0]"
    assert "measurement.position_m[0]: |1.00e+30| > 1e4 limit" in str(info.value)
    with pytest.raises(hgdo.InputError) as info:
        ctrl.step(hgdo.Measurement(), hgdo.Setpoint("attitude", thrust_n=-5e3), 2)
    assert info.value.field == "setpoint.thrust_n"
    assert "|5.00e+03| > 1e3 limit" in str(info.value)
    with pytest.raises(hgdo.InputError) as info:
        ctrl.step(hgdo.Measurement(gyro_radps=(0, 0, math.nan)), hgdo.Setpoint.hover(), 3)
    assert info.value.field == "measurement.gyro_radps[2]"


def test_wrong_types_and_shapes_raise_clear_errors():
    ctrl = hgdo.Controller()
    with pytest.raises(ValueError, match=r"measurement\.position_m: expected 3"):
        ctrl.step(hgdo.Measurement(position_m=(0, 0)), hgdo.Setpoint.hover(), 1)
    with pytest.raises(ValueError, match="setpoint.mode"):
        ctrl.step(hgdo.Measurement(), hgdo.Setpoint(mode="fly"), 1)
    with pytest.raises(TypeError):
        ctrl.step({"position_m": (0, 0, 0)}, hgdo.Setpoint.hover(), 1)
    with pytest.raises(TypeError):
        hgdo.Controller(params={"eps1": 0.01})
    with pytest.raises(ValueError, match="tick"):
        ctrl.step(hgdo.Measurement(), hgdo.Setpoint.hover(), -1)
    with pytest.raises(TypeError, match="structured array"):
        ctrl.run_batch(np.zeros((5, 12)), hgdo.setpoint_array(5))


def test_batch_equals_single_steps():
    n = 500
    t = np.arange(n) * 1e-3
    pos = np.stack([0.1 * np.sin(t), 0.05 * np.cos(2 * t), 0.4 + 0.1 * t], axis=1)
    vel = np.gradient(pos, 1e-3, axis=0)
    eta = np.stack([0.02 * np.sin(5 * t), -0.01 * np.cos(3 * t), 0.1 * t], axis=1)
    gyro = np.stack([0.1 * np.cos(5 * t), 0.03 * np.sin(3 * t), 0.1 + 0 * t], axis=1)
    meas = hgdo.measurement_array(pos, vel, eta, gyro)
    sps = hgdo.setpoint_array(n, position_m=np.tile([0.0, 0.0, 0.5], (n, 1)))
    batch = hgdo.Controller().run_batch(meas, sps, first_tick=1)
    single = hgdo.Controller()
    for i in range(n):
        out = single.step(hgdo.Measurement(pos[i], vel[i], eta[i], gyro[i]),
                          hgdo.Setpoint.hover((0.0, 0.0, 0.5)), i + 1)
        # the same C on the same float32 inputs: bit-identical
        for name in hgdo.OUTPUT_DTYPE.names:
            np.testing.assert_array_equal(batch[name][i], out[name], err_msg=name)
