"""The active-tracking Gymnasium environment: registration, checker, determinism, runs, vectors, safety, policy."""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from controllers.safety import SafetyParams
from scenes.loader import SceneError
from sim.envs import ENV_ID, ActiveTrackingEnv, FlightStackPolicy
from sim.envs.active_tracking import WALL_TIME_COLUMNS
from sim.envs.reward import RewardWeights, tracking_reward
from sim.loop.frame_row import CSV_COLUMNS

# chase_car, stripped to what builds fast: the road loop, the target and the buildings
SMALL = {"camera.width": 160, "camera.height": 120, "environment.texture_px": 256, "environment.trees": 0,
         "environment.distractor_cars": 0, "environment.pedestrians": 0, "duration_s": 2.0}
ZERO = np.zeros(6, np.float32)


def _env(**kw) -> ActiveTrackingEnv:
    return ActiveTrackingEnv("chase_car", {**SMALL, **kw.pop("overrides", {})}, **kw)


# ------------------------------------------------------------------ registration and the checker
@pytest.mark.rendering
def test_make_in_a_fresh_interpreter_through_the_module_prefix():
    # Gymnasium >= 1.0 reads no entry points: the id names the module that registers it, or it is imported first
    code = ("import gymnasium, numpy as np\n"
            f"env = gymnasium.make('sim.envs:{ENV_ID}', scene='chase_car', overrides={SMALL!r})\n"
            "obs, info = env.reset(seed=1)\n"
            "obs, r, term, trunc, info = env.step(np.zeros(6, np.float32))\n"
            "print(type(env.unwrapped).__name__, sorted(obs), info['frame'])\n"
            "env.close()\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=os.environ)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split("\n")[-2] == "ActiveTrackingEnv ['gimbal', 'image', 'vehicle'] 1"


@pytest.mark.rendering
def test_check_env_passes():
    env = gymnasium.make(ENV_ID, scene="chase_car", overrides=SMALL, tracker="oracle", render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    # unbounded physical read-outs (rates, velocities) are the only remarks allowed
    other = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert not other, other
    env.close()


@pytest.mark.rendering
def test_bad_arguments_are_refused():
    with pytest.raises(SceneError, match="no_such_scene"):
        ActiveTrackingEnv("no_such_scene")
    with pytest.raises(SceneError, match="camera.width"):
        ActiveTrackingEnv("chase_car", {"camera.width": 1})
    with pytest.raises(ValueError, match="obs_size"):
        _env(obs_size=(0, 96))
    with pytest.raises(ValueError, match="unknown tracker"):
        _env(tracker="bogus")
    with pytest.raises(ValueError, match="make the env with tracker='cpcf'"):
        FlightStackPolicy(_env(), tracker="cpcf")
    env = _env()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)
    env.reset(seed=1)
    with pytest.raises(ValueError, match="6 finite numbers"):
        env.step(np.zeros(5))
    # refused at the call, with one line naming what is wrong, not flattened or cast
    for action, what in ((np.zeros((2, 3)), r"shape \(2, 3\)"), (np.zeros((1, 6)), r"shape \(1, 6\)"),
                         (np.zeros(6, complex), "complex128"), ([0, 0, 0, 0, 0, "1"], "<U"),
                         ([0.0] * 5 + [math.nan], "nan"), (np.full(6, np.inf, np.float32), "inf")):
        with pytest.raises(ValueError, match=what) as caught:
            env.step(action)
        assert "\n" not in str(caught.value) and "6 finite numbers" in str(caught.value)
    _, _, term, trunc, info = env.step(np.array([0, 0, 0, 0, 0, 1]))  # integers are real numbers
    assert not (term or trunc) and info["frame"] == 1  # the refused actions flew nothing
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    env.close()
    # an observation larger than the off-screen buffer (the 160x120 camera) is refused when the env is made
    for size in ((200, 120), (160, 121)):
        with pytest.raises(ValueError, match=f"obs_size {size[0]}x{size[1]} exceeds the scene's off-screen buffer "
                                             "160x120"):
            _env(obs_size=size)
    env = _env(obs_size=(160, 120))  # as large as the buffer: fits
    obs, _ = env.reset(seed=1)
    assert obs["image"].shape == (120, 160, 3)
    env.close()


# ------------------------------------------------------------------ determinism and runs
def _rollout(env: ActiveTrackingEnv, seed: int, actions: np.ndarray):
    obs, _ = env.reset(seed=seed)
    images, rewards = [obs["image"]], []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        images.append(obs["image"])
        rewards.append(r)
        if term or trunc:
            break
    return np.stack(images), np.array(rewards)


@pytest.mark.rendering
def test_same_seed_and_actions_give_bit_identical_observations_and_rewards():
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 6)).astype(np.float32)
    env = _env(overrides={"disturbances.sensor_noise_std": 3.0})  # a seeded random stream in every frame
    a_img, a_rew = _rollout(env, 5, actions)
    b_img, b_rew = _rollout(_env(overrides={"disturbances.sensor_noise_std": 3.0}), 5, actions)
    c_img, _ = _rollout(env, 6, actions)
    assert len(a_rew) == 20 and np.array_equal(a_img, b_img) and np.array_equal(a_rew, b_rew)
    assert not np.array_equal(a_img, c_img)  # the seed is the scene seed: another town, other noise
    env.close()


@pytest.mark.rendering
def test_reset_seed_builds_the_world_uavtrack_run_flies(tmp_path):
    from scenes.loader import load_scene
    from sim.loop.runner import ClosedLoop, RunOptions

    env = _env()
    _, info = env.reset(seed=11)
    csv = tmp_path / "frames.csv"
    ClosedLoop(load_scene("chase_car", {**SMALL, "seed": 11}), RunOptions(tracker="oracle", duration_s=0.1),
               frames_csv=csv).run()
    header, first = (line.split(",") for line in csv.read_text().splitlines()[:2])
    row = dict(zip(header, first))
    for col in ("truth_x", "truth_y", "truth_w", "truth_h", "visible", "target_x", "target_y", "uav_z", "pan", "tilt"):
        assert float(row[col]) == pytest.approx(info[col], rel=1e-5, abs=1e-6), col
    assert info["seed"] == 11
    # the frames.csv figures, under its names (wall times aside)
    assert set(CSV_COLUMNS) - set(WALL_TIME_COLUMNS) <= set(info)
    env.close()


# ------------------------------------------------------------------ how an episode ends
@pytest.mark.rendering
def test_truncation_at_max_steps_and_at_the_scene_duration():
    env = _env(max_steps=3)
    env.reset(seed=1)
    ends = [env.step(ZERO)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]  # (terminated, truncated)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)
    env.close()
    env = _env(overrides={"duration_s": 0.2})  # 6 frames: frame 0 at reset, then 5 steps
    env.reset(seed=1)
    ends = [env.step(ZERO)[2:4] for _ in range(5)]
    assert ends == [(False, False)] * 4 + [(False, True)]
    env.close()


@pytest.mark.rendering
def test_termination_once_the_target_is_out_of_view_for_lost_after_s():
    lost_after_s = 0.2  # 6 frames at 30 Hz
    env = _env(overrides={"duration_s": 4.0}, lost_after_s=lost_after_s)
    env.reset(seed=1)
    pan_away = np.array([1, 0, 0, 0, 0, 0], np.float32)  # the gimbal pans at full rate: the target leaves the image
    infos, rewards, term = [], [], False
    while not term:
        _, r, term, trunc, info = env.step(pan_away)
        assert not trunc, "the episode ran to its end without the target leaving the view"
        infos.append(info)
        rewards.append(r)
    n = math.ceil(lost_after_s * 30)
    assert len(infos) > n and info["out_of_view_s"] == pytest.approx(n / 30)
    assert [i["truth"]["in_frame"] for i in infos[-n - 1:]] == [True] + [False] * n  # n frames out, the last n
    assert all(i["out_of_view_s"] < lost_after_s - 1e-9 for i in infos[:-1])  # not a frame earlier
    assert info["crash"] is None and rewards[-1] == -RewardWeights().out_of_view - (
        RewardWeights().action_rate * info["reward_terms"]["action_rate"])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)
    env.close()


@pytest.mark.rendering
def test_a_crash_ends_the_episode_with_its_reason_and_the_crash_penalty():
    env = _env(overrides={"duration_s": 4.0}, lost_after_s=1e9)  # never end on loss: only the crash ends it
    obs, _ = env.reset(seed=1)
    env._command.mixer.mix = lambda thrust, torque: np.zeros(4)  # motors off: it falls from 12 m
    steps, term, trunc = 0, False, False
    while not (term or trunc):
        last_obs = obs
        obs, r, term, trunc, info = env.step(ZERO)
        steps += 1
        if not term:
            assert info["crash"] is None
    assert term and not trunc, "the episode ended without a crash"
    assert info["crash"].startswith("crash into the ground at t=") and 30 < steps < 90  # about 1.6 s of free fall
    assert r == -RewardWeights().crash and info["reward_terms"] is None
    # the world is no longer valid: the observation is the last frame's, as is the info (but the reason)
    assert all(np.array_equal(obs[key], last_obs[key]) for key in obs) and info["frame"] == steps - 1
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ZERO)
    env.reset(seed=1)  # a new episode flies again
    assert env.step(ZERO)[4]["crash"] is None
    env.close()


# ------------------------------------------------------------------ vector env
@pytest.mark.rendering
def test_async_vector_env_runs_two_envs_each_with_its_renderer():
    make = functools.partial(gymnasium.make, f"sim.envs:{ENV_ID}", scene="chase_car", overrides=SMALL)
    vec = gymnasium.vector.AsyncVectorEnv([make, make], context="spawn")
    try:
        obs, info = vec.reset(seed=[1, 2])
        for _ in range(3):
            obs, rew, term, trunc, info = vec.step(np.zeros((2, 6), np.float32))
        assert obs["image"].shape == (2, 96, 128, 3) and obs["image"].dtype == np.uint8
        assert not np.array_equal(obs["image"][0], obs["image"][1])  # two seeds, two towns
        assert rew.shape == (2,) and np.all(np.isfinite(rew)) and list(info["seed"]) == [1, 2]
    finally:
        vec.close()


# ------------------------------------------------------------------ safety
@pytest.mark.rendering
def test_random_and_diving_actions_never_fly_below_the_floor():
    floor = SafetyParams().min_height_m - SafetyParams().climb_first_tolerance_m
    env = _env(overrides={"duration_s": 6.0}, lost_after_s=1e9)  # never terminate on loss: fly the whole time
    rng = np.random.default_rng(3)
    lowest, overrides = math.inf, 0
    for episode in range(3):
        env.reset(seed=episode)
        airspace = env.airspace
        done = False
        while not done:
            a = rng.uniform(-1, 1, 6).astype(np.float32)
            if episode == 2:
                a[4] = -1.0  # always descending at full rate while darting about
            _, _, term, trunc, info = env.step(a)
            done = term or trunc
            xy = np.array([[info["uav_x"], info["uav_y"]]])
            lowest = min(lowest, info["uav_z"] - float(airspace.floor(xy, 0.0)[0]))
            overrides += info["envelope_override"]
        assert info["crash"] is None
    assert lowest >= floor, lowest
    assert overrides > 0  # the diving episode had to be held back
    env.close()


def _building_run(avoid: str, frames: int):
    """The env flown forward at 3 m/s from 5 m before a building's side, 6 m up, with ``avoid``; its infos."""
    from sim.world.solids import Obstacles
    from sim.world.strike import vehicle_extent

    from tests.sim.strike_paths import approach

    probe = _env()
    probe.reset()
    ob = Obstacles.of_town(probe.world.town)
    i, start, yaw = approach(ob, None, "building", vehicle_extent(probe.cfg.vehicle), height=6.0, run_up=5.0)
    speed = probe.action_scale.horizontal_speed
    probe.close()
    env = _env(overrides={"duration_s": 8.0, "flight.safety.avoid": avoid, "vehicle.start_pos_m": list(start),
                          "vehicle.start_yaw_deg": math.degrees(yaw)}, lost_after_s=1e9)
    env.reset()
    action = np.zeros(6, np.float32)
    action[2] = 3.0 / speed
    steps = []
    for _ in range(frames):
        _, reward, term, trunc, info = env.step(action)
        steps.append((reward, term, trunc, info))
        if term or trunc:
            break
    env.close()
    return ob.names[i], steps


@pytest.mark.rendering
def test_flown_into_a_building_with_no_obstacle_rule_the_episode_ends_naming_it():
    name, steps = _building_run("none", 120)
    reward, term, trunc, info = steps[-1]
    assert term and not trunc and len(steps) < 120
    assert info["collision"] == name and info["crash"].startswith(f"struck {name} at t=")
    assert reward == -RewardWeights().crash
    assert all(s[3]["collision"] is None and s[3]["crash"] is None for s in steps[:-1])


@pytest.mark.rendering
def test_the_envelope_keeps_the_same_commands_out_of_the_building():
    name, steps = _building_run("all", 120)  # four seconds: the flight above went in after two
    assert len(steps) == 120 and not any(s[1] for s in steps)
    assert all(s[3]["collision"] is None and s[3]["crash"] is None for s in steps)
    assert any(s[3]["envelope_override"] for s in steps)  # it was held back: stopped, climbed over the roof


# ------------------------------------------------------------------ reward
def test_reward_terms():
    w = RewardWeights()
    size = (640, 480)
    ref = 100.0
    centred = np.array([320 - 50 + 1, 240 - 50 + 1, 100.0, 100.0])  # 1-based box centred on the image
    perfect = tracking_reward(centred, 1.0, True, size, ref, ZERO, ZERO, w)
    assert perfect.total == pytest.approx(1.0) and perfect.centring == pytest.approx(1.0)
    far = np.array([320 - 12.5 + 1, 240 - 12.5 + 1, 25.0, 25.0])  # a quarter of the reference: hovering far away
    assert tracking_reward(far, 1.0, True, size, ref, ZERO, ZERO, w).total == pytest.approx(math.exp(-2.0))
    close = np.array([320 - 200 + 1, 240 - 200 + 1, 400.0, 400.0])
    assert tracking_reward(close, 1.0, True, size, ref, ZERO, ZERO, w).total < 0.2
    lost = tracking_reward(np.full(4, np.nan), 0.0, False, size, ref, ZERO, ZERO, w)
    assert lost.total == -w.out_of_view and lost.out_of_view == 1.0
    jerk = tracking_reward(centred, 1.0, True, size, ref, np.ones(6), -np.ones(6), w)
    assert jerk.action_rate == pytest.approx(4.0) and jerk.total == pytest.approx(1.0 - 4.0 * w.action_rate)


# ------------------------------------------------------------------ the classic stack as a policy
@pytest.mark.rendering
def test_flight_stack_policy_keeps_the_target_centred_at_the_reference_size():
    env = _env(overrides={"duration_s": 5.0}, tracker="oracle")
    obs, info = env.reset(seed=7)
    policy = FlightStackPolicy(env)
    policy.reset(obs, info)
    done, terms, still = False, [], []
    while not done:
        obs, r, term, trunc, info = env.step(policy.act(obs, info))
        done = term or trunc
        terms.append(info["reward_terms"])
        assert obs["track"][4] == 1.0  # the oracle's confidence, a frame late
    assert not term and all(t["out_of_view"] == 0.0 for t in terms)
    late = terms[len(terms) // 2:]
    assert np.mean([t["centring"] for t in late]) > 0.8 and np.mean([t["size_match"] for t in late]) > 0.6
    env.close()
