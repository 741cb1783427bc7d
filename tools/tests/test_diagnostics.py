"""The learning diagnostics on cases whose answer is known: I(z; clip) from f's q, what each z
does, and α's information about z with its interval."""

import math

import numpy as np

from vmsr_train.train_affordance import information
from vmsr_train.train_subroutines import clip_diagnostics


def test_clip_information_is_zero_for_uninformative_q_and_log_k_for_one_hot():
    k = 4
    flat = np.full((100, k), 1 / k)
    sharp = np.eye(k)[np.arange(100) % k]
    actions = np.tile(np.array([[3, 3, 1, 3]]), (100, 1))
    assert abs(clip_diagnostics(flat, actions)["information_nats"]) < 1e-9
    d = clip_diagnostics(sharp, actions)
    assert abs(d["information_nats"] - math.log(k)) < 1e-6
    assert abs(d["max_q_mean"] - 1.0) < 1e-9


def test_per_z_histogram_and_net_turn():
    q = np.array([[0.9, 0.1], [0.8, 0.2], [0.1, 0.9]])
    actions = np.array([[1, 1, 3], [1, 3, 3], [2, 2, 2]])
    d = clip_diagnostics(q, actions, turn_deg=30.0)
    z0, z1 = d["per_z"]
    assert z0["clips"] == 2 and z1["clips"] == 1
    assert z0["actions_by_position"][0] == [0.0, 1.0, 0.0, 0.0]  # both start with left
    assert z0["actions_by_position"][2] == [0.0, 0.0, 0.0, 1.0]
    assert abs(z0["mean_net_turn_deg"] - 45.0) < 1e-9  # (2 + 1) / 2 lefts x 30°
    assert abs(z1["mean_net_turn_deg"] + 90.0) < 1e-9
    assert abs(z0["forward_fraction"] - 0.5) < 1e-9


def test_alpha_information_is_about_log_k_when_alpha_knows_z_and_zero_when_it_guesses():
    rng = np.random.default_rng(0)
    k, n = 4, 2000
    z = rng.integers(0, k, n)
    knows = np.log(np.clip(np.eye(k)[z], 1e-6, None))
    guesses = np.log(np.full((n, k), 1 / k))
    good, bad = information(knows, z, k), information(guesses, z, k)
    assert good["nats"] > math.log(k) - 0.01 and good["lo"] <= good["nats"] <= good["hi"]
    assert abs(bad["nats"]) < 0.01 and bad["lo"] < 0.01 < good["lo"]
    assert information(knows[:0], z[:0], k)["nats"] is None
