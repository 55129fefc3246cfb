import itertools
import math

import cv2
import numpy as np
import pytest

from scenes.config import DisturbanceConfig
from scenes.loader import load_scene
from sim.sensors.degradation import ImageDegrader, blur_kernel_from_rate
from sim.world.disturbances import RotorVibration, Wind
from sim.loop.jitter import JitterMeter
from sim.loop.record import RunRecord
from sim.sensors.camera import Intrinsics
from sim.world import World


def test_imbalance_force_scales_with_rotor_speed_squared():
    cfg = DisturbanceConfig(imbalance_gmm=10.0, harmonics=(1.0,), hover_rotor_rpm=6000.0)
    vib = RotorVibration(cfg, np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]), np.array([1, -1, 1, -1]),
                         4.0, np.random.default_rng(0))
    omega = 6000 * 2 * math.pi / 60
    peak = []
    for thrust in (4.0, 16.0):  # 4x thrust = 2x speed = 4x force
        forces = [np.linalg.norm(vib.body_wrench(np.array([thrust, 0, 0, 0]), 1e-4)[0]) for _ in range(2000)]
        peak.append(max(forces))
    assert abs(peak[0] - 10e-6 * omega**2) / (10e-6 * omega**2) < 0.01
    assert abs(peak[1] / peak[0] - 4.0) < 0.05


def _array_body_wrench(vib, phase, thrusts, dt):
    """The rotor wrench as the array formula it was written as (the compiled kernel must match it bit for bit)."""
    omega = vib.omega_hover * np.sqrt(np.maximum(thrusts, 0.0) / vib.hover_thrust)
    phase = (phase + vib.spin * omega * dt) % (2 * math.pi)
    ang = np.arange(1, len(vib.harmonics) + 1, dtype=float)[None, :] * phase[:, None]
    mag = vib.imbalance * omega[:, None] ** 2 * vib.harmonics[None, :]
    f = np.zeros((4, 3))
    f[:, 0] = (mag * np.cos(ang)).sum(axis=1)
    f[:, 1] = (mag * np.sin(ang)).sum(axis=1)
    return phase, f.sum(axis=0), np.cross(vib.r, f).sum(axis=0)


@pytest.mark.parametrize("harmonics", [(1.0,), (1.0, 0.35), (1.0, 0.35, 0.2, 0.1)])
def test_rotor_kernel_is_bit_identical_to_the_array_formula(harmonics):
    cfg = DisturbanceConfig(imbalance_gmm=300.0, harmonics=harmonics)
    rng = np.random.default_rng(4)
    vib = RotorVibration(cfg, rng.uniform(-0.2, 0.2, (4, 2)), np.array([1, -1, 1, -1]), 3.7, rng)
    phase = vib.phase.copy()
    act = np.zeros(9)
    idx = np.array([2, 3, 5, 8])  # the thrusts sit at scattered activation addresses
    out = np.empty((2, 3))
    for k in range(500):
        thrusts = rng.uniform(-0.5, 9.0, 4)  # negative thrust spins nothing
        act[idx] = thrusts
        phase, force, torque = _array_body_wrench(vib, phase, thrusts, 1 / 1200)
        vib.wrench_into(act, idx, 1 / 1200, out)
        assert np.array_equal(vib.phase, phase) and np.array_equal(out[0], force) and np.array_equal(out[1], torque), k


def test_wind_blocks_repeat_the_per_step_gusts_bit_for_bit():
    cfg = DisturbanceConfig(wind_mps=(1.5, -0.5, 0.0), gust_std_mps=2.0, gust_tau_s=0.5)
    one, block = Wind(cfg, np.random.default_rng(9)), Wind(cfg, np.random.default_rng(9))
    per_step = np.array([one.step(1 / 600) for _ in range(40)])
    filled = np.concatenate([block.fill(1 / 600, np.empty((n, 3))) for n in (1, 5, 10, 24)])
    assert np.array_equal(per_step, filled) and np.array_equal(one.gust, block.gust)
    # the exact OU update of the original formula
    rng, gust = np.random.default_rng(9), np.zeros(3)
    a = math.exp(-(1 / 600) / 0.5)
    for k in range(40):
        gust = a * gust + 2.0 * math.sqrt(1 - a * a) * rng.standard_normal(3)
        assert np.array_equal(per_step[k], cfg.wind_mps + gust)
    calm = Wind(DisturbanceConfig(wind_mps=(3.0, 0.0, 0.0)), np.random.default_rng(0)).fill(0.01, np.empty((4, 3)))
    assert np.array_equal(calm, np.tile([3.0, 0.0, 0.0], (4, 1)))


def test_vibration_reaches_the_camera_at_the_rotor_frequency():
    from sim.loop.runner import ClosedLoop, RunOptions

    jitter = {}
    for imb in (0.0, 120.0):
        cfg = load_scene("vibration", {"environment.texture_px": 256, "disturbances.imbalance_gmm": imb})
        rec = ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=2.0)).run()
        jitter[imb] = (rec.jitter_rms_deg, rec.jitter_hz)
    assert jitter[0.0] == (None, None)  # no imbalance: the meter is not even built
    rms, freq = jitter[120.0]
    hover_hz = 5400 / 60
    assert rms > 0.15 and 0.85 * hover_hz < freq < 1.3 * hover_hz  # rotor speed band (speed ~ sqrt(thrust))


def test_wind_pushes_a_hovering_vehicle_downwind():
    world = World(load_scene("chase_car", {"environment.texture_px": 256, "disturbances.wind_mps": [6.0, 0.0, 0.0]}))
    world.set_motor_thrusts(np.full(4, world.rotors.hover_thrust))
    world.step(int(1.0 / world.dt))
    assert world.uav_velocity()[0] > 0.5


def test_gusts_are_seeded_with_the_configured_spread_and_correlation_time():
    cfg = DisturbanceConfig(gust_std_mps=2.0, gust_tau_s=0.5)
    w1, w2 = Wind(cfg, np.random.default_rng(1)), Wind(cfg, np.random.default_rng(1))
    s1 = np.array([w1.step(0.01) for _ in range(40000)])
    s2 = np.array([w2.step(0.01) for _ in range(40000)])
    assert np.array_equal(s1, s2)
    other = np.array([Wind(cfg, np.random.default_rng(2)).step(0.01) for _ in range(3)])
    assert not np.array_equal(other, s1[:3])
    x = s1[2000:, 0]
    assert abs(x.std() - 2.0) < 0.3
    lag = 50  # one correlation time (0.5 s at 10 ms): an OU process has decorrelated to 1/e
    r = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert abs(r - math.exp(-1)) < 0.1


def test_image_degradations():
    img = np.full((48, 64, 3), 100, np.uint8)
    dim = ImageDegrader(DisturbanceConfig(exposure_gain=0.5), np.random.default_rng(0), img.shape).apply(img.copy())
    assert dim.mean() == pytest.approx(50, abs=0.5)
    noisy = ImageDegrader(DisturbanceConfig(sensor_noise_std=8.0), np.random.default_rng(0), img.shape).apply(img.copy())
    assert 7.0 < noisy.astype(float).std() < 9.0
    again = ImageDegrader(DisturbanceConfig(sensor_noise_std=8.0), np.random.default_rng(0), img.shape).apply(img.copy())
    assert np.array_equal(noisy, again)
    rng = np.random.default_rng(3)
    tex = rng.integers(0, 256, img.shape, dtype=np.uint8)
    jpg = ImageDegrader(DisturbanceConfig(jpeg_quality=20), rng, img.shape).apply(tex.copy())
    assert np.abs(jpg.astype(int) - tex).mean() > 5


def test_blur_kernel_length_follows_rate():
    k = blur_kernel_from_rate(np.array([0.0, 1.0, 0.0]), 0.01, 500.0)  # 5 px horizontal smear
    assert k is not None and k.shape[1] >= 5 and np.isclose(k.sum(), 1.0)
    assert np.count_nonzero(k.sum(axis=0)) >= 5 and np.count_nonzero(k.sum(axis=1)) == 1
    assert blur_kernel_from_rate(np.array([0.0, 0.01, 0.0]), 0.01, 500.0) is None


def test_jitter_meter_finds_the_rotor_band_and_ignores_slow_motion():
    dt = 1 / 1200
    t = np.arange(6000) * dt
    def rots(amp_deg, hz, drift_deg):
        out = np.empty((len(t), 3, 3))
        for i, ti in enumerate(t):
            a = math.radians(amp_deg * math.sin(2 * math.pi * hz * ti) + drift_deg * math.sin(2 * math.pi * 0.5 * ti))
            out[i] = [[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]]
        return out
    meter = JitterMeter(dt)
    for r in rots(0.3, 90.0, 5.0):
        meter.add(r)
    rms, hz = meter.result()
    assert abs(rms - 0.3 / math.sqrt(2)) < 0.02 and abs(hz - 90.0) < 1.0
    slow = JitterMeter(dt)
    for r in rots(0.0, 90.0, 5.0):
        slow.add(r)
    assert slow.result()[0] < 0.01


class _ReferenceJitter(JitterMeter):
    """The meter as first written: one sample at a time, the angle path accumulated in Python."""

    def __init__(self, dt):
        super().__init__(dt)
        self._prev, self._path_buf, self._m = None, np.empty((self.segment, 3)), 0

    def add(self, cam_rot):
        from sim.sensors.degradation import small_rotation

        if self._prev is not None:
            self._angle += np.degrees(small_rotation(self._prev.T @ cam_rot))
        self._prev = np.array(cam_rot, float)
        self._path_buf[self._m] = self._angle
        self._m += 1
        if self._m == self.segment:
            self._fold(self._path_buf)
            self._m = 0

    def result(self):
        if self._m >= 64:
            self._fold(self._path_buf[: self._m].copy())
            self._m = 0
        self._n = 0
        return super().result()


@pytest.mark.parametrize("n_samples", [5000, 4096, 40])  # a partial last segment; whole segments; too few
def test_jitter_blocks_give_the_per_sample_result_bit_for_bit(n_samples):
    rng = np.random.default_rng(3)
    rots = np.empty((n_samples, 3, 3))
    for i in range(n_samples):  # a camera shaking about all three axes around a slow turn
        a = 0.01 * rng.standard_normal(3) + np.array([0.0, 0.0, 1e-3 * i])
        rots[i] = cv2.Rodrigues(a)[0]
    ref, single, blocks = _ReferenceJitter(1 / 1200), JitterMeter(1 / 1200), JitterMeter(1 / 1200)
    for r in rots:
        ref.add(r)
        single.add(r)
    k = 0
    for n in itertools.cycle((10, 7, 1, 33)):  # blocks that straddle the segment boundary
        blocks.add_block(rots[k:k + n])
        k += n
        if k >= n_samples:
            break
    expect = ref.result()
    assert single.result() == expect and blocks.result() == expect
    assert (expect[0] is None) == (n_samples < 64)


def _row(k, uav, target, truth_box):
    from sim.loop.frame_row import FrameRow

    nan3 = np.full(3, math.nan)
    return FrameRow(k=k, t=k / 30, truth_box=np.asarray(truth_box, float), visible=1.0, in_frame=True,
                    target_pos=np.asarray(target, float), target_vel=np.zeros(3), target_yaw=0.0, tracked=False,
                    track_box=np.full(4, math.nan), score=math.nan, confidence=math.nan, h_k=math.nan,
                    uav_pos=np.asarray(uav, float), uav_vel=np.zeros(3), uav_rot=np.eye(3), cam_pos=np.zeros(3),
                    cam_rot=np.eye(3), gimbal=np.zeros(2), gimbal_rates=np.zeros(2), gimbal_errors=np.zeros(2),
                    target_est=nan3, target_vel_est=nan3, setpoint_pos=nan3, mode="chase", lost=False,
                    standoff_error_m=0.0, brightness=100.0, render_s=0.0, truth_s=0.0, track_s=0.0, control_s=0.0)


def test_stress_metrics_from_the_streaming_record():
    rec = RunRecord(load_scene("chase_car"), "oracle", True, 200, Intrinsics.from_fov(64, 48, 60.0))
    ang = np.linspace(0, 2 * np.pi * 1.2, 200)
    sides = np.linspace(10, 50, 200)
    for k in range(200):
        rec.add(_row(k, [10 * np.cos(ang[k]), 10 * np.sin(ang[k]), 5.0], np.zeros(3), [1, 1, sides[k], sides[k]]))
    d = rec.summary()["disturbances"]
    assert abs(d["orbit_angle_deg"] - 432) < 1
    lo, hi = np.percentile(sides, [5, 95])
    assert abs(d["scale_ratio"] - hi / lo) < 1e-9


class _LastFrame:
    def __init__(self):
        self.frames = []

    def on_frame(self, row, bgr, result):
        self.frames.append(bgr.copy())

    def on_event(self, event):
        pass

    def close(self, error=None):
        pass


@pytest.mark.rendering
@pytest.mark.parametrize("mode,scene", [("subframes", "fast_motion"), ("kernel", "vibration")])
def test_motion_blur_smooths_frames(mode, scene):
    """Sub-exposures smear the moving scene; the kernel smears by the camera's rotation (vibration here)."""
    import cv2

    from sim.loop.runner import ClosedLoop, RunOptions

    sharpness = {}
    for blur in ("off", mode):
        cfg = load_scene(scene, {"environment.texture_px": 512, "disturbances.motion_blur": blur,
                                         "disturbances.exposure_ms": 30.0, "disturbances.blur_subframes": 6})
        obs = _LastFrame()
        ClosedLoop(cfg, RunOptions(tracker="oracle", duration_s=1.5), observer=obs).run()
        sharpness[blur] = np.mean([cv2.Laplacian(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY), cv2.CV_64F).var()
                                   for f in obs.frames[-15:]])
    assert sharpness[mode] < 0.97 * sharpness["off"]
