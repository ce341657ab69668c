"""`spotbench robot run` end to end without a robot: the MPU-6050 driver and the PCA9685 on their
register bytes (against the emulated chips, whose behaviour follows the datasheets), the attitude
filter against the simulator's attitude, and the unchanged run loop driving the simulator through
the emulated I2C bus: it walks as deploy-check does, sits down and releases on a fall and on
Ctrl-C/SIGTERM, keeps its deadlines on a slow bus, rides out failed transfers on a noisy one and
stops on a chip that stays silent, and logs what replays."""

from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from spotbench.cli import main
from spotbench.commands.deploy_check import deploy_check
from spotbench.deploy import Controller, mpu6050, pca9685, poses
from spotbench.deploy.attitude import TiltFilter
from spotbench.deploy.i2c import HardwareError
from spotbench.deploy.imu import CALIBRATION_SAMPLES
from spotbench.deploy.mounting import parse_mount
from spotbench.deploy.pca9685 import Pca9685
from spotbench.deploy.runtime import RunOptions, dry_run, termination_tilt
from spotbench.deploy.steplog import SIT, STAND, WALK, read_log, replay
from spotbench.envs.spot_env import SpotMicroEnv
from spotbench.errors import UsageError
from spotbench.evaluate.rehearsal import (
    BusFaults,
    EmulatedBus,
    EmulatedMpu6050,
    EmulatedOutputEnable,
    EmulatedPca9685,
    SimClock,
    SimulatedFeet,
    SimulatedRobot,
    rehearse,
    rotation_vector,
)
from spotbench.evaluate.watch import from_controller
from spotbench.seeds import STUDY, block
from spotbench.sim.sensors import roll_pitch


@pytest.fixture(scope="module")
def export(tiny_runs):
    """A PPO policy trained with foot contacts (flat-contact), exported."""
    return tiny_runs["ppo"][1]


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


# --- the chips ---------------------------------------------------------------------------------
def test_mpu6050_driver_configures_and_decodes_as_the_register_map_says():
    chip = EmulatedMpu6050(None, np.eye(3))
    driver = mpu6050.Mpu6050(EmulatedBus({0x68: chip}), sleep=lambda s: None)
    assert driver.start() == "MPU-6050"
    r = chip.registers
    # awake on the gyro PLL; DLPF 4; +-2000 deg/s (FS_SEL 3) and +-16 g (AFS_SEL 3) in bits 4:3
    assert (r[0x6B], r[0x19], r[0x1A], r[0x1B], r[0x1C], r[0x1D]) == (0x01, 0, 4, 0x18, 0x18, 0)
    # big-endian two's complement: accel z 0x0800 = 2048 counts = 1 g; gyro x 0xFF5C = -164 = -10 deg/s
    r[0x3B:0x49] = bytes([0, 0, 0, 0, 0x08, 0x00, 0xF1, 0x60, 0xFF, 0x5C, 0, 0, 0x7F, 0xFF])
    sample = driver.read()
    assert sample.raw.tolist() == [0, 0, 2048, -3744, -164, 0, 32767]
    assert sample.accel[2] == pytest.approx(9.81) and sample.gyro[0] == pytest.approx(math.radians(-10.0))
    assert sample.gyro[2] == pytest.approx(math.radians(32767 / 16.4))  # full scale, 2000 deg/s
    # an MPU-6500 is accepted and gets its accelerometer low-pass in ACCEL_CONFIG2
    other = EmulatedMpu6050(None, np.eye(3), who_am_i=0x70)
    assert mpu6050.Mpu6050(EmulatedBus({0x68: other}), sleep=lambda s: None).start() == "MPU-6500"
    assert other.registers[0x1D] == 4


def test_a_missing_or_wrong_imu_is_one_line():
    with pytest.raises(HardwareError) as missing:
        mpu6050.Mpu6050(EmulatedBus({}), bus_number=1).start()
    assert "no IMU answered at 0x68 on I2C bus 1" in _one_line(missing)
    with pytest.raises(HardwareError) as wrong:
        mpu6050.Mpu6050(EmulatedBus({0x68: EmulatedMpu6050(None, np.eye(3), who_am_i=0x98)})).start()
    assert "answered WHO_AM_I 0x98" in _one_line(wrong) and "0x68 MPU-6050, 0x70 MPU-6500" in str(wrong.value)
    with pytest.raises(HardwareError) as no_pca:
        Pca9685(EmulatedBus({})).check(" on I2C bus 1")
    assert "no PCA9685 answered at 0x40 on I2C bus 1" in _one_line(no_pca)


def test_the_emulated_pca9685_decodes_the_drivers_writes_as_the_datasheet_says():
    chip = EmulatedPca9685()
    bus = EmulatedBus({0x40: chip})
    assert math.isnan(chip.pulse_us(0))  # power-on: asleep, every output full-off
    bus.write_byte_data(0x40, pca9685.MODE1, pca9685.ALLCALL)  # awake, no auto-increment
    bus.write_byte_data(0x40, pca9685.PRE_SCALE, 0x79)
    assert chip.registers[pca9685.PRE_SCALE] == 0x1E  # PRE_SCALE is blocked while awake
    bus.write_i2c_block_data(0x40, 0x06, [0, 0, 0x33, 0x01])  # without AI every byte lands in 0x06
    assert list(chip.registers[0x06:0x0A]) == [0x01, 0, 0, pca9685.FULL]
    chip.registers[0x06 + 4 * 5 : 0x06 + 4 * 5 + 4] = bytes([0, 0, 0x33, 0x01])  # a pulse a killed run left
    assert 0 < chip.pulse_us(5) < math.inf
    driver = Pca9685(bus)
    driver.start(sleep=lambda s: None)
    assert chip.frequency_hz == pytest.approx(50.0, abs=0.05) and chip.registers[pca9685.MODE1] & pca9685.RESTART == 0
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))  # it does not come back with the restart
    wanted = np.array([500.0, 1500.0, 2500.0])
    driver.write(wanted, [0, 1, 15])
    counts = (0x79 + 1) / pca9685.OSCILLATOR_HZ * 1e6  # one count, 4.88 us
    assert [abs(chip.pulse_us(ch) - us) <= counts / 2 for ch, us in zip([0, 1, 15], wanted)] == [True] * 3
    bus.write_i2c_block_data(0x40, 0x06 + 4 * 3, [0x00, 0x10, 0x00, 0x00])  # full-on bit
    assert chip.pulse_us(3) == math.inf
    driver.release()  # ALL_LED_OFF_H full-off reaches every channel
    assert all(math.isnan(chip.pulse_us(ch)) for ch in range(16))


def test_the_mount_is_a_rotation_chip_to_body():
    assert np.array_equal(parse_mount("x,y,z"), np.eye(3))
    upside_down = parse_mount("x,-y,-z")
    assert np.array_equal(upside_down @ np.array([0.0, 0.0, -9.81]), [0.0, 0.0, 9.81])
    quarter = parse_mount("y,-x,z")  # chip X points left: a forward rate shows on the chip's -Y
    assert np.array_equal(quarter @ np.array([0.0, -1.0, 0.0]), [1.0, 0.0, 0.0])
    for bad in ("x,y", "x,x,z", "x,y,-z", "a,b,c"):
        with pytest.raises(UsageError) as err:
            parse_mount(bad)
        assert bad in _one_line(err)


# --- the attitude filter against the simulator -------------------------------------------------
FILTER_RMS_BOUND = 0.01
FILTER_MAX_BOUND = 0.04


def test_the_filter_tracks_the_simulators_roll_and_pitch_while_walking(export):
    """Fed the body's true rate (its mean over each control step, which the chip's ~20 Hz low-pass
    gives) and the simulator's true specific force, over walking episodes on flat and rough ground,
    the filter stays within FILTER_RMS_BOUND RMS (the simulated IMU's own attitude noise is 0.01 rad)
    and FILTER_MAX_BOUND at worst. Measured: RMS 0.004-0.006 roll, 0.008 pitch; max 0.020 (over
    4 x 10 s: 0.0055, 0.0070, max 0.027)."""
    controller = Controller.load(export)
    errors = []
    for terrain, seed in (("flat", 0), ("rough", 1)):
        env = SpotMicroEnv(terrain=terrain, contact_sensing=True)
        try:
            obs, _ = env.reset(seed=seed)
            state = env.world.state()
            tilt = TiltFilter(env.dt)
            tilt.reset(state.rotation.T @ np.array([0.0, 0.0, 9.81]))
            controller.reset()
            for _ in range(250):
                obs, _, terminated, _, _ = env.step(controller.act(obs))
                previous, state = state, env.world.state()
                rate = rotation_vector(previous.rotation.T @ state.rotation) / env.dt
                force = state.rotation.T @ ((state.linear_velocity - previous.linear_velocity) / env.dt + [0, 0, 9.81])
                errors.append(np.subtract(tilt.update(rate, force), roll_pitch(state.rotation)))
                assert not terminated
        finally:
            env.close()
    errors = np.array(errors)
    rms = np.sqrt((errors**2).mean(axis=0))
    assert rms.max() < FILTER_RMS_BOUND and np.abs(errors).max() < FILTER_MAX_BOUND, (rms, np.abs(errors).max())


# --- the run loop through the emulated hardware -------------------------------------------------
def test_the_emulated_robot_walks_as_deploy_check_does(export, tiny_runs, tmp_path):
    """On deploy-check's seeds, from the same standing start, the robot's loop (driver, filter,
    12-bit pulses, calibration inverse) walks the distance the controller walks in the simulator's
    own path. Measured on the tiny PPO policy's 1 s episodes: 0.168/0.164/0.158 m against
    0.165/0.154/0.155 m (mean 4% apart)."""
    check = deploy_check(export, episodes=3)
    assert check["agree"], check["reason"]
    assert check["seeds"] == block(STUDY, 3)
    seconds = check["horizon"] * Controller.load(export).control_dt
    runs = [
        rehearse(Controller.load(export), seed=s, seconds=seconds, start="stand", log_path=tmp_path / f"{s}.npz")
        for s in check["seeds"]
    ]
    theirs = np.array([row["distance"] for row in check["export"]])
    mine = np.array([r.distance for r in runs])
    assert abs(mine.mean() - theirs.mean()) < 0.1 * theirs.mean() and np.abs(mine - theirs).max() < 0.03
    for r in runs:
        calibration = r.robot.calibration
        assert r.result.reason == f"walked the {seconds:g} s asked for" and not r.fell and r.result.released
        assert r.result.walk_steps == check["horizon"] and r.result.overruns == r.result.held == 0
        assert all(math.isnan(r.pca.pulse_us(ch)) for ch in range(16))  # released: full-off
        seen = np.array(r.robot.pulses_seen)  # every pulse on the chip inside the calibration's limits
        assert (seen >= calibration.min_us - 2.5).all() and (seen <= calibration.max_us + 2.5).all()
        assert np.sqrt((r.attitude_error**2).mean()) < 0.02  # noisy IMU through the chip and filter
    # the log reproduces: the same export replays the actions exactly, another one does not
    log = read_log(tmp_path / f"{check['seeds'][0]}.npz")
    assert set(np.unique(log["phase"])) == {WALK, SIT} and log["pulses"].shape == (len(log["phase"]), 12)
    assert replay(log, Controller.load(export)).agrees
    assert not replay(log, Controller.load(tiny_runs["ars"][1])).agrees


def test_a_fall_sits_down_and_releases(export):
    r = rehearse(Controller.load(export), seed=2, seconds=10.0, start="rest", tip_over=(3.6, 1.2))
    assert r.result.fell and r.result.reason.startswith("fell: roll") and "0.7 rad" in r.result.reason
    phases = r.result.log.column("phase")
    assert phases[0] == STAND and phases[-1] == SIT and (phases == WALK).sum() < 40
    assert (phases == SIT).sum() == round(poses.SIT_SECONDS / 0.02)  # the whole sit-down, then release
    assert np.allclose(r.result.log.column("targets")[-1], poses.rest_pose())
    assert r.result.released and all(math.isnan(r.pca.pulse_us(ch)) for ch in range(16))


class _Signalling(SimClock):
    """Sends this process real signals at given simulated times."""

    schedule: list[tuple[float, signal.Signals]] = []

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        while self.schedule and self.now() >= self.schedule[0][0]:
            signal.raise_signal(self.schedule.pop(0)[1])


@pytest.mark.parametrize(
    ("signals", "reason", "sat_down"),
    [
        ([(1.6, signal.SIGINT)], "SIGINT (Ctrl-C) during the stand-up", True),
        ([(3.5, signal.SIGTERM)], "SIGTERM during the walk", True),
        (
            [(1.6, signal.SIGINT), (2.0, signal.SIGINT)],
            "SIGINT (Ctrl-C) during the stand-up; SIGINT (Ctrl-C) during the sit-down: released at once",
            False,
        ),
    ],
)
def test_ctrl_c_and_sigterm_release_the_servos(export, signals, reason, sat_down):
    _Signalling.schedule = list(signals)
    previous = signal.getsignal(signal.SIGINT)
    r = rehearse(Controller.load(export), seed=0, seconds=None, start="rest", clock_type=_Signalling)
    assert signal.getsignal(signal.SIGINT) is previous  # the loop's handlers are gone again
    assert r.result.reason == reason and r.result.released
    assert all(math.isnan(r.pca.pulse_us(ch)) for ch in range(16))
    sits = (r.result.log.column("phase") == SIT).sum()
    assert sits == round(poses.SIT_SECONDS / 0.02) if sat_down else 0 < sits < 25


def test_the_loop_keeps_absolute_deadlines_and_holds_late_commands(export):
    """At 30 kHz the twelve channel writes take 22 ms of a 20 ms period: a step overruns, the next
    starts 7 ms late, its command is ready 12 ms after its deadline (> the 10 ms margin) and is held;
    the deadlines stay on the grid start + k*dt."""
    r = rehearse(Controller.load(export), seed=0, seconds=1.0, start="stand", bus_hz=30_000)
    log, res = r.result.log, r.result
    held = log.column("held")
    assert res.overruns > 20 and res.held == held.sum() > 20 and res.missed == 0
    k = log.column("time") / 0.02
    assert np.allclose(k, np.round(k), atol=1e-9) and np.all(np.diff(np.round(k)) == 1)
    pulses = log.column("pulses")
    late = np.flatnonzero(held)
    assert late[0] > 0 and np.array_equal(pulses[late], pulses[late - 1])  # the last command held
    lateness = log.column("lateness")
    assert (lateness[held] > 0.01).all() and (lateness[~held] <= 0.01).all() and lateness[held].max() < 0.02


def test_failed_transfers_on_a_noisy_bus_are_ridden_out(export, tmp_path):
    """With 10 % of the IMU's burst reads and servo writes failing, each tried twice, the
    calibration and the walk go on: a read failing twice holds the last reading, a channel write
    failing twice that servo's last pulse while the others are written; each is counted and
    logged, and the robot walks about as far as without failures (measured, tiny PPO policy,
    3 s: 0.827 m against 0.804 m; 3 reads and 30 frames failed twice, 303 transfers retried)."""
    controller = Controller.load(export)
    clean = rehearse(controller, seed=3, seconds=3.0, start="stand")
    faults = BusFaults(0.1, seed=1)
    noisy = rehearse(controller, 3, 3.0, "stand", log_path=tmp_path / "noisy.npz", faults=faults)
    res, log = noisy.result, noisy.result.log
    assert res.reason == "walked the 3 s asked for" and res.released and not res.failed and not noisy.fell
    held, failed = log.column("imu_held"), log.column("write_failed")
    assert res.imu_misses == held.sum() > 0 and res.write_misses == failed.sum() > 10 and res.retries > 50
    i = np.flatnonzero(held)
    assert i.min() > 0  # the first tick read
    for column in ("raw", "attitude"):
        assert np.array_equal(log.column(column)[i], log.column(column)[i - 1]), column  # the last reading stands
    commanded = np.array([controller.pulse_widths(q) for q in log.column("targets")])
    pulses, i = log.column("pulses"), np.flatnonzero(failed)
    stale = pulses[i] != commanded[i]  # a failed frame: its failed channels hold the pulse before
    assert stale.any(axis=1).all() and stale.sum() < 3 * len(i)
    assert np.array_equal(pulses[i][stale], pulses[i - 1][stale])
    assert np.isnan(noisy.attitude_error[held]).all() and not np.isnan(noisy.attitude_error[~held]).any()
    assert abs(noisy.distance - clean.distance) < 0.1 * clean.distance, (noisy.distance, clean.distance)
    assert replay(read_log(tmp_path / "noisy.npz"), controller).agrees  # held readings: what the policy saw


def _loop_start(r) -> float:
    """Simulated time of the loop's first tick: its read follows the calibration's."""
    return r.robot.truth[CALIBRATION_SAMPLES][0]


def test_an_imu_outage_sits_the_robot_down(export):
    """Silent for 80 ms (4-5 ticks), the IMU is ridden out; silent for 100 ms (the 6th tick),
    the robot sits down (the sit-down needs no IMU) and releases; the command fails. The same
    silence ends a dry run, and one during the gyro calibration refuses to start."""
    faults = BusFaults(outages=((0x68, 2.0, 2.08), (0x68, 3.0, math.inf)))
    r = rehearse(Controller.load(export), seed=0, seconds=None, start="stand", faults=faults)
    res, phases = r.result, r.result.log.column("phase")
    assert res.reason == "the MPU-6050 at 0x68 stopped answering (Remote I/O error) for 0.10 s"
    assert res.outage and res.failed and res.released and not res.fell
    time, held = res.log.column("time") + _loop_start(r), res.log.column("imu_held")
    assert 4 <= held[time < 2.5].sum() <= 5  # ridden out
    assert (phases[time < 3.09] == WALK).all() and 3.09 < time[phases == SIT][0] < 3.13  # the 6th tick sits it down
    assert (phases == SIT).sum() == round(poses.SIT_SECONDS / 0.02)
    assert all(math.isnan(r.pca.pulse_us(c)) for c in range(16))
    dry = rehearse(Controller.load(export), seed=0, seconds=5.0, dry_run=True, faults=faults)
    assert dry.result.reason == res.reason and dry.result.failed and dry.result.steps < 5.0 / 0.02
    with pytest.raises(HardwareError) as refused:
        rehearse(Controller.load(export), seed=0, seconds=1.0, faults=BusFaults(outages=((0x68, 0.5, math.inf),)))
    assert _one_line(refused).endswith("stopped answering (Remote I/O error) during the gyro calibration, for 0.10 s")


def test_a_servo_board_outage_ends_the_run_and_says_the_release_failed(export):
    """Silent for 80 ms, the PCA9685 is ridden out (the servos hold its last pulses); silent for
    100 ms, nothing can sit the robot down: the run ends, the full-off write is tried 10 times
    over 0.9 s, and the summary says to cut the servos' power. A board back within that second
    is released."""
    faults = BusFaults(outages=((0x40, 2.0, 2.08), (0x40, 3.0, math.inf)))
    r = rehearse(Controller.load(export), seed=0, seconds=None, start="stand", faults=faults)
    res = r.result
    assert res.reason == "the PCA9685 at 0x40 stopped answering (Remote I/O error) for 0.10 s: no sit-down possible"
    assert res.release_error == "full-off: Remote I/O error, 10 tries" and "THE RELEASE FAILED" in res.summary()
    assert res.failed and not any(math.isnan(r.pca.pulse_us(c)) for c in range(12))  # still pulsing
    time = res.log.column("time") + _loop_start(r)
    assert 4 <= res.log.column("write_failed")[time < 2.5].sum() <= 5 and 3.09 < time[-1] < 3.13  # the 6th
    back = BusFaults(outages=((0x40, 3.0, 3.5),))
    r = rehearse(Controller.load(export), seed=0, seconds=None, start="stand", faults=back)
    assert r.result.release == "full-off" and not r.result.release_error and r.result.outage
    assert all(math.isnan(r.pca.pulse_us(c)) for c in range(16))


def test_the_oe_pin_cuts_the_pulses_at_the_release_even_when_the_bus_cannot(export, monkeypatch):
    """With a GPIO line on the board's OE pin, the outputs follow the chip while walking, and OE
    goes high at the release. When the board no longer answers on I2C, OE still turns every
    output off, but the release counts as failed (OE holds only while the command runs); an OE
    line that fails is said too, and fails the command, though the full-off write got through."""
    walk = rehearse(Controller.load(export), seed=0, seconds=1.0, start="stand", output_enable=True)
    assert walk.result.release == "full-off, OE high" and walk.distance > 0.05 and not walk.result.failed
    assert "servos released (full-off, OE high)" in walk.result.summary() and walk.pca.oe_high
    faults = BusFaults(outages=((0x40, 2.0, math.inf),))
    r = rehearse(Controller.load(export), seed=0, seconds=None, start="stand", faults=faults, output_enable=True)
    assert r.result.outage and r.result.failed and "THE RELEASE FAILED" in r.result.summary()
    assert r.result.release_error.endswith("10 tries; OE is high, but only until this command exits")
    assert r.pca.oe_high and all(math.isnan(r.pca.pulse_us(c)) for c in range(16))  # every output off

    def broken(self) -> None:
        raise RuntimeError("the line was released")  # gpiod's errors are not OSErrors

    monkeypatch.setattr(EmulatedOutputEnable, "disable", broken)
    r = rehearse(Controller.load(export), seed=0, seconds=1.0, start="stand", output_enable=True)
    assert r.result.release == "full-off" and r.result.oe_error == "RuntimeError: the line was released"
    assert r.result.failed and "THE OE PIN FAILED" in r.result.summary()
    assert all(math.isnan(r.pca.pulse_us(c)) for c in range(16))  # the full-off write still went out


def test_a_frame_writes_every_channel_it_can_and_abandons_a_hanging_bus():
    """Pca9685.write against the emulated chip, transfers failing as planned: a failed channel
    keeps its pulse on the chip while the others get theirs; two failing in a row leave the rest
    of the frame for the next one; FrameError names what was not written."""
    chip = EmulatedPca9685()
    bus = EmulatedBus({0x40: chip})
    driver = Pca9685(bus)
    driver.start(sleep=lambda s: None)
    channels = list(range(6))
    driver.write(np.full(6, 1000.0), channels)
    plan = iter([False, True, False, False, False, False])  # channel 1 fails
    bus._fails = lambda address, block: next(plan)
    with pytest.raises(pca9685.FrameError) as one:
        driver.write(np.full(6, 2000.0), channels)
    assert one.value.channels == [1] and one.value.errno == 121
    assert [round(chip.pulse_us(c)) for c in channels] == [2001, 1000, 2001, 2001, 2001, 2001]
    plan = iter([False, True, True])  # channels 1 and 2 fail: the bus, not a glitch
    with pytest.raises(pca9685.FrameError) as two:
        driver.write(np.full(6, 1500.0), channels)
    assert two.value.channels == [1, 2, 3, 4, 5]  # only channel 0 written
    assert [round(chip.pulse_us(c)) for c in channels] == [1498, 1000, 2001, 2001, 2001, 2001]


def test_a_rotated_mount_reads_the_same_and_a_wrong_one_is_refused(export):
    quarter = parse_mount("y,-x,z")
    plain = rehearse(Controller.load(export), seed=1, seconds=0.5, start="stand")
    turned = rehearse(Controller.load(export), seed=1, seconds=0.5, start="stand", mount=quarter)
    assert np.array_equal(plain.result.log.column("attitude"), turned.result.log.column("attitude"))
    assert np.array_equal(plain.result.log.column("targets"), turned.result.log.column("targets"))
    assert not np.array_equal(plain.result.log.column("raw"), turned.result.log.column("raw"))
    with pytest.raises(HardwareError) as err:
        rehearse(Controller.load(export), seed=1, seconds=0.5, start="stand", chip_mount=parse_mount("x,-y,-z"))
    assert "tell --mount how the IMU is mounted" in _one_line(err)


def test_the_robot_commands_end_to_end(export, tmp_path, capsys):
    log = tmp_path / "sim.npz"
    assert main(["robot", "sim", str(export), "--seconds", "1", "--log", str(log), "--i2c-errors", "0.05"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1].startswith("stopped: walked the 1 s asked for; servos released (full-off)")
    assert "; I2C: " in out[-1] and "; I2C: 0 transfers retried" not in out[-1]
    assert main(["robot", "replay", str(log), str(export)]) == 0
    replayed = capsys.readouterr().out.strip().splitlines()
    assert replayed[0].startswith("the run stopped: walked the 1 s asked for; 225 steps (50 walking); 0 held;")
    assert "; retries " in replayed[0] and replayed[0].endswith("; released (full-off)")
    assert replayed[-1] == "reproduced"
    for args, words in (
        (["robot", "run", str(export), "--bus", "99", "--feet", "17,27,22,23", "--dry-run"], "no I2C bus /dev/i2c-99"),
        (["robot", "run", str(export)], "trained with foot contacts"),
        (["robot", "run", str(export), "--imu-address", "0x90"], "outside the 7-bit I2C address range"),
        (["robot", "run", str(export), "--mount", "x,y,-z"], "mirror image"),
        (["robot", "replay", str(tmp_path / "none.npz"), str(export)], "missing log"),
        (["robot", "sim", str(export), "--i2c-errors", "1"], "'1' is not a chance from 0 to below 1"),
        (["robot", "run", str(export), "--oe-pin", "4b"], "'4b' is not a GPIO line"),
        (["robot", "run", str(export), "--feet", "17,27,22,23", "--oe-pin", "22"], "--oe-pin 22 is one of the --feet"),
    ):
        assert main(args) == 2, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], (args, lines)
    assert not log.with_name(".sim.tmp.npz").exists()


def test_dry_run_reads_the_sensors_and_never_writes_the_servo_board(export):
    controller = Controller.load(export)
    env = SpotMicroEnv(config=from_controller(controller).env_config(seconds=1.0))
    try:
        env.reset(seed=0)
        robot = SimulatedRobot(env, controller.calibration, np.random.default_rng(0))
        clock = SimClock(robot)
        board = EmulatedPca9685()
        power_on = bytes(board.registers)
        bus = EmulatedBus({0x40: board, 0x68: EmulatedMpu6050(robot, np.eye(3))}, clock)
        lines: list[str] = []
        options = RunOptions(max_tilt=termination_tilt(controller), seconds=1.0)
        result = dry_run(bus, controller, options, clock, lines.append, SimulatedFeet(robot))
    finally:
        env.close()
    assert bytes(board.registers) == power_on  # not one register written
    assert result.reason == "read for 1 s" and result.steps == 50 and len(lines) == 1 + 2
    assert lines[0].startswith("MPU-6050 at 0x68; gyro offset") and "feet 1111" in lines[1]
    attitude = result.log.column("attitude")
    assert np.abs(attitude).max() < 0.05 and abs(result.log.column("accel")[:, 2].mean() - 9.81) < 0.3


def test_a_committed_study_export_takes_its_fall_limit_from_the_run_beside_it():
    """The verdict study's exports predate controller.json's termination record; each sits in its
    run directory, whose config.json has the tilt the policy was trained to fall at."""
    from pathlib import Path

    from spotbench.deploy.bundle import ExportError

    export = (
        Path(__file__).parent.parent / "docs" / "verdict-study" / "runs" / "ars" / "flat-contact" / "seed4" / "export"
    )
    controller = Controller.load(export)
    assert "termination" not in controller.spec
    assert termination_tilt(controller, None, export) == 0.7
    assert termination_tilt(controller, 0.5, export) == 0.5
    with pytest.raises(UsageError, match="looser"):
        termination_tilt(controller, 0.9, export)
    with pytest.raises(ExportError, match="--max-tilt"):
        termination_tilt(controller)
