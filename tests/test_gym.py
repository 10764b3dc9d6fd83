"""The Gymnasium environment: the checker, episodes, determinism, scenario changes."""

from __future__ import annotations

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import sim  # noqa: E402
from sim.frontends.gym import ENV_ID, OBSERVATION, TrackEnv  # noqa: E402
from sim.studies.bench import HeadingLaw  # noqa: E402

NAMES = [name for name, *_ in OBSERVATION]
SHORT = {"simulation.time_limit": 20.0}


def _law(obs: np.ndarray) -> np.ndarray:
    """The benchmark's heading law on the observation vector."""
    law, o = HeadingLaw(), dict(zip(NAMES, obs, strict=True))
    return np.array([law.wheelbase * o["path_curvature"] - law.heading_gain *
                     o["heading_error"] + law.offset_gain * o["lookahead_offset"] /
                     o["lookahead_distance"]])


def _episode(env, policy, seed=0, options=None):
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards = [obs], []
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        observations.append(obs)
        rewards.append(reward)
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            return np.array(observations), np.array(rewards), terminated, truncated, info


def test_the_environment_checker_passes():
    from gymnasium.utils.env_checker import check_env

    env = TrackEnv(overrides=SHORT)
    check_env(env, skip_render_check=True)
    env.close()


def test_registered_and_made_by_id():
    env = gymnasium.make(ENV_ID, overrides=SHORT)
    assert env.unwrapped.spec.id == ENV_ID and env.action_space.shape == (1,)
    assert env.action_space.high[0] == pytest.approx(0.5)  # the steering limit
    env.close()


def test_a_random_episode_leaves_the_road_and_is_terminated():
    env = TrackEnv()
    env.action_space.seed(3)
    obs, rewards, terminated, truncated, info = _episode(env, lambda _: env.action_space.sample())
    assert terminated and not truncated and info["status"] == "left_road"
    assert rewards[-1] < -100  # the failure penalty on the last step


def test_a_scripted_episode_drives_the_whole_track_and_is_truncated():
    env = TrackEnv()
    obs, rewards, terminated, truncated, info = _episode(env, _law)
    assert truncated and not terminated and info["status"] == "finished"
    # the same law through the closed loop: the same run, tick for tick
    loop = sim.run(controller=HeadingLaw())
    # (the last observation is the state the loop judged finished: its trace's last row)
    assert loop.status == "finished" and len(obs) == loop.metrics["ticks"]
    xt = loop.trace.column("cross_track_error").to_numpy()
    np.testing.assert_array_equal(obs[:, NAMES.index("cross_track_error")], xt)
    assert -rewards.sum() > np.sum(xt[1:] ** 2)  # ηxt² plus the steering-rate terms


def test_the_same_seed_gives_the_same_observations_and_a_time_limit_truncates():
    env = TrackEnv(overrides=SHORT)
    a = _episode(env, _law, seed=7)
    b = _episode(env, _law, seed=7)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[3] and a[4]["status"] == "time_limit" and len(a[0]) == 2001


def test_options_change_the_scenario():
    env = TrackEnv(overrides=SHORT)
    first = env.reset(seed=0)[0]
    wet = env.reset(options={"scenario": "brands-hatch", "overrides": SHORT})[0]
    assert env.experiment.track.name == "BrandsHatch"
    assert wet[NAMES.index("vx")] != first[NAMES.index("vx")]  # its own start speed
    with pytest.raises(RuntimeError, match="reset"):
        TrackEnv(overrides=SHORT).step(np.zeros(1))


def test_actions_outside_the_box_are_clipped():
    env = TrackEnv(overrides=SHORT)
    runs = []
    for action in (5.0, 0.5):  # 0.5 rad is the steering limit
        env.reset()
        runs.append([env.step(np.array([action]))[0] for _ in range(30)])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0][-1][NAMES.index("steering")] > 0.3  # it does steer
