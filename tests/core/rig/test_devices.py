"""Device-side models (no I/O): the drive's rules, encoder quantization and wrap, the drive pole."""
import math

import numpy as np
import pytest

from torsion import params
from torsion.model import ChainModel
from torsion.rig import ad4, mvp
from torsion.rig.devices import Ad4Device, MvpDevice, RigPlant
from torsion.rig.encoder import LOAD_GEOMETRY, MOTOR_GEOMETRY
from torsion.rig.errors import RigConfigError


def rig(pole=None):
    p = params.load("lofaro2008")
    if pole:
        p = p.with_motor(__import__("dataclasses").replace(p.motor, drive_pole_rad_s=pole))
    plant = RigPlant(p, step_s=1e-4)
    return plant, MvpDevice(plant, node=4), Ad4Device(plant, 0, MOTOR_GEOMETRY), Ad4Device(plant, 1, LOAD_GEOMETRY)


def req(cmd, arg=None, node=4):
    return mvp.MvpRequest(node, cmd, arg)


def test_drive_starts_disabled_and_w_does_nothing_until_en():
    plant, drive, *_ = rig()
    assert drive.handle(req("ST"), 0.0)[0] == mvp.encode_value_reply(4, mvp.ST_DISABLED, 4)
    drive.handle(req("W", 2047), 0.0)
    assert plant.velocity_rad_s(0.2, 0) == 0.0          # disabled: open bridge, no torque
    drive.handle(req("EN"), 0.2)
    w = plant.velocity_rad_s(0.4, 0)
    # full duty, 24 V, no viscous damping: speed -> V / K_e = 562.3 rad/s with tau = J R/(K_t K_e) = 8.2 ms
    assert w == pytest.approx(24.0 / 0.042685, rel=1e-3)
    st = drive.handle(req("ST"), 0.4)[0]
    assert int(st[7:11], 16) & mvp.ST_DISABLED == 0 and int(st[7:11], 16) & mvp.ST_MOVING


def test_parameters_set_silently_and_query_with_width():
    _, drive, *_ = rig()
    assert drive.handle(req("AC", 100), 0.0)[0] == b""
    assert drive.handle(req("AC"), 0.0)[0] == b"\r\n0004 0064\r\n"
    assert drive.handle(req("LA", -1000), 0.0)[0] == b""
    assert drive.handle(req("LA"), 0.0)[0] == b"\r\n0004 FFFFFC18\r\n"


def test_node_filtering_and_broadcast():
    plant, drive, *_ = rig()
    assert drive.handle(req("ST", node=5), 0.0) == (b"", None)      # another drive's request
    reply, ev = drive.handle(req("EN", node=0), 0.0)                 # broadcast: executed, silent
    assert reply == b"" and drive.enabled
    assert drive.handle(req("ST", node=0), 0.0)[0] == b""            # broadcast query: nobody answers


def test_ok_mode_acknowledges_actions_and_checksum_mode():
    _, drive, *_ = rig()
    assert drive.handle(req("EN"), 0.0)[0] == b""
    drive.handle(req("OK", 1), 0.0)
    assert drive.handle(req("DI"), 0.0)[0] == b"\r\nOK\r\n"
    drive.handle(req("CK", 1), 0.0)
    assert drive.handle(req("AC"), 0.0)[0] == mvp.encode_value_reply(4, 0, 4, checksum_mode=True)


def test_errors_are_recorded_not_answered():
    _, drive, *_ = rig()
    assert drive.handle(req("JUMP"), 0.0)[0] == b""
    assert drive.handle(req("ERR"), 0.0)[0] == mvp.encode_value_reply(4, mvp.ERR_UNKNOWN_COMMAND, 4)
    assert drive.handle(req("POS", 5), 0.0)[0] == b""
    assert drive.handle(req("ERR"), 0.0)[0] == mvp.encode_value_reply(4, mvp.ERR_READ_ONLY, 4)
    assert drive.handle(req("W", 5000), 0.0)[0] == b""
    assert drive.handle(req("ERR"), 0.0)[0] == mvp.encode_value_reply(4, mvp.ERR_BAD_ARGUMENT, 4)


def test_sm_caps_the_duty():
    plant, drive, *_ = rig()
    drive.handle(req("SM", 1024), 0.0)
    drive.handle(req("W", 2047), 0.0)
    drive.handle(req("EN"), 0.0)
    assert plant.duty == pytest.approx(1024 / 2047)


def test_encoder_quantization_matches_plant_angle():
    plant, drive, menc, lenc = rig()
    drive.handle(req("W", 300), 0.0)
    drive.handle(req("EN"), 0.0)
    for t in (0.01, 0.05, 0.13):
        c = ad4.decode_reply(menc.handle(ad4.Ad4Request("read_position"), b"\x01", t), "read_position")[1].count
        th = plant.angle_rad(t, 0)
        assert c == math.floor(th * 4 * 1024 * 6.75 / (2 * math.pi))
        cl = ad4.decode_reply(lenc.handle(ad4.Ad4Request("read_position"), b"\x01", t), "read_position")[1].count
        assert cl == math.floor(plant.angle_rad(t, 1) * 10000 / (2 * math.pi))


def test_counter_wraps_at_24_bits_and_status_flags_carry():
    plant, drive, _, _ = rig()
    enc = Ad4Device(plant, 0, MOTOR_GEOMETRY, initial_count=ad4.COUNTER_MODULUS - 10)
    assert enc.count(0.0) == ad4.COUNTER_MODULUS - 10
    drive.handle(req("W", 2047), 0.0)
    drive.handle(req("EN"), 0.0)
    c = enc.count(0.05)
    assert c < 1_000_000   # wrapped past 2**24
    st = enc.handle(ad4.Ad4Request("read_status"), b"\x55", 0.05)[0]
    assert st & ad4.STATUS_CARRY and st & ad4.STATUS_UP


def test_init_counter_presets_the_count():
    plant, _, enc, _ = rig()
    raw = ad4.encode_init_counter(4, 1234)
    assert enc.handle(ad4.Ad4Request("init_counter", mode=4, preset=1234), raw, 0.0) == ad4.encode_init_reply(raw)
    assert enc.count(0.0) == 1234


@pytest.mark.parametrize("pole", [None, 70.0])
def test_plant_step_matches_core_model_discretization(pole):
    plant, drive, *_ = rig(pole)
    drive.handle(req("W", 1024), 0.0)
    drive.handle(req("EN"), 0.0)
    p = plant.model.params
    model = ChainModel(p, input="duty")
    d = model.discretize(0.05)
    x = d.Bd * (1024 / 2047)
    plant.advance_to(0.05)
    np.testing.assert_allclose(plant.x, x, rtol=1e-6, atol=1e-9)


def test_drive_pole_slows_the_current_rise():
    # speed 20 ms after a full-duty step: the mechanical-electrical lag alone (J R / (K_t K_e) = 8.2 ms)
    # gives ~0.91 of the final speed; a 70 rad/s drive pole adds a 14.3 ms lag in series (two-lag
    # estimate ~0.54): the speed must be clearly lower, by more than 20 %
    speeds = []
    for pole in (None, 70.0):
        plant, drive, *_ = rig(pole)
        drive.handle(req("W", 2047), 0.0)
        drive.handle(req("EN"), 0.0)
        speeds.append(plant.velocity_rad_s(0.02, 0))
    assert speeds[1] < 0.8 * speeds[0]


def test_plant_needs_motor_electrics():
    with pytest.raises(RigConfigError, match="motor"):
        RigPlant(params.load("whalley2000"))


def test_a_delay_in_the_set_reaches_the_bridge_that_much_later_and_a_power_cycle_at_once():
    """Issue 18 item 1 (the emulator with a delay): the set's delay_s delays what the drive executes (W,
    EN, DI) on its way to the bridge, exactly (4 ms on the 0.1 ms grid: the delayed plant is the plain
    one 4 ms later, to rounding), without delay states in the stepped model; a power cycle is not delayed."""
    import dataclasses
    p = params.load("lofaro2008")
    plain, delayed = RigPlant(p, step_s=1e-4), RigPlant(dataclasses.replace(p, delay_s=4e-3), step_s=1e-4)
    assert delayed.model.delay_s == 0.0 and delayed.x.size == plain.x.size     # a queue, not 40 delay states
    seen = {}
    for plant, t0 in ((plain, 0.104), (delayed, 0.1)):        # the same commands, to the plain plant 4 ms later
        d = MvpDevice(plant, node=4)
        d.handle(req("W", 1024), t0)
        d.handle(req("EN"), t0)
        if plant is delayed:
            assert plant.velocity_rad_s(0.1039, 0) == 0.0      # not yet at the bridge
        a = [plant.angle_rad(t, 0) for t in (0.11, 0.13, 0.1499)]
        d.handle(req("W", 3000), t0 + 0.05)                # a negative duty 50 ms later
        seen[plant is delayed] = a + [plant.angle_rad(t, 0) for t in (0.16, 0.17, 0.25)]
    assert seen[True] == pytest.approx(seen[False], rel=1e-9, abs=1e-12)
    assert seen[True][2] > 0.1 and seen[True][-1] < seen[True][-2]     # it moved, and turned back
    # a power cycle: disabled at once, the queued W dropped
    d = MvpDevice(delayed, node=4)
    assert delayed.duty == 0.0 and not delayed.enabled and not delayed._queue
