"""Perturbed scenes: each named factor lies beyond its training range, changes what it names (and,
for camera jitter, lighting and textures, nothing else), and reaches recipes and the environments;
unperturbed scenes are untouched (tests/test_shipped_bytes.py checks their bytes)."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from dataengine.errors import RecipeError
from dataengine.recipe import parse_recipe
from dataengine.sources.pybullet import sim
from dataengine.sources.pybullet.assets import NUM_TEXTURES, texture_path
from dataengine.sources.pybullet.perturb import FACTORS, perturbed_randomization
from dataengine.sources.pybullet.randomization import Randomization
from dataengine.sources.pybullet.source import PyBulletParams, PyBulletSource

TRAIN = Randomization()
SEED = 11


def _world(perturb=None, task="pick_and_place", seed=SEED):
    src = PyBulletSource(PyBulletParams(tasks=[task], cameras=["front", "left_shoulder"], height=16, width=16,
                                        perturb=perturb), "t")
    return src.build_world(sim.client(), task, seed)


def _distractors(world) -> int:
    return sum(name.startswith("distractor_") for name in world.scene.bodies)


def test_the_params_name_every_factor():
    allowed = typing.get_args(typing.get_args(PyBulletParams.model_fields["perturb"].annotation)[0])
    assert set(allowed) == set(FACTORS)


def test_every_range_lies_beyond_training():
    r = {f: perturbed_randomization(TRAIN, f) for f in FACTORS}
    assert r["camera_jitter"].camera_jitter_m >= 3 * TRAIN.camera_jitter_m
    assert r["camera_jitter"].camera_jitter_deg >= 3 * TRAIN.camera_jitter_deg
    assert r["lighting"].light_elevation_deg[1] < TRAIN.light_elevation_deg[0]
    assert r["lighting"].light_colour_jitter > TRAIN.light_colour_jitter
    assert r["distractors"].num_distractors[0] > TRAIN.num_distractors[1]
    assert r["object_size"].object_scale[0] > TRAIN.object_scale[1]
    assert perturbed_randomization(TRAIN, None) is TRAIN
    with pytest.raises(ValueError, match="unknown perturbation 'fog'"):
        perturbed_randomization(TRAIN, "fog")


def test_with_randomisation_off_only_the_factor_is_on():
    r = perturbed_randomization(Randomization(enabled=False), "lighting")
    assert r.enabled and r.light and not (r.camera_jitter or r.table_texture or r.distractors)


def test_camera_jitter_scales_the_same_draw():
    base, pert = _world(), _world("camera_jitter")
    nominal = _world_nominal_cameras()
    for b, p, n in zip(base.cameras, pert.cameras, nominal):
        np.testing.assert_allclose(p.T_static[:3, 3] - n, 4 * (b.T_static[:3, 3] - n), atol=1e-9)
    assert base.look == pert.look


def _world_nominal_cameras():
    params = PyBulletParams(tasks=["pick_and_place"], cameras=["front", "left_shoulder"], height=16, width=16,
                            randomization=Randomization(camera_jitter=False))
    src = PyBulletSource(params, "t")
    return [c.T_static[:3, 3] for c in src.build_world(sim.client(), "pick_and_place", SEED).cameras]


def test_lighting_changes_the_light_alone():
    base, pert = _world(), _world("lighting")
    elevation = np.degrees(np.arcsin(pert.look.light_direction[2]))
    assert 10 <= elevation <= 30
    assert pert.look.table_rgba == base.look.table_rgba and pert.look.wall_texture == base.look.wall_texture
    np.testing.assert_array_equal(pert.cameras[0].T_static, base.cameras[0].T_static)


def test_textures_are_held_out_patterns_of_the_same_draw():
    for seed in range(SEED, SEED + 4):
        base, pert = _world(seed=seed), _world("textures", seed=seed)
        for name in ("table_texture", "floor_texture", "wall_texture"):
            b, p = getattr(base.look, name), getattr(pert.look, name)
            assert p == (None if b is None else b + NUM_TEXTURES)
    seen = {open(texture_path(i), "rb").read() for i in range(NUM_TEXTURES)}
    assert all(open(texture_path(NUM_TEXTURES + i), "rb").read() not in seen for i in range(8))


def test_distractors_and_object_size():
    assert _distractors(_world()) <= 2
    assert 4 <= _distractors(_world("distractors")) <= 6
    assert 1.2 <= _world("object_size").task.scale <= 1.3


def test_a_recipe_takes_a_factor_and_names_a_bad_one():
    recipe = {"name": "p", "sources": [{"name": "panda", "type": "pybullet", "episodes": 1,
                                         "params": {"perturb": "lighting"}}]}
    assert parse_recipe(recipe, "r.yaml").sources[0].params["perturb"] == "lighting"
    recipe["sources"][0]["params"]["perturb"] = "fog"
    with pytest.raises(RecipeError, match=r"sources\[0\]\.params\.perturb"):
        parse_recipe(recipe, "r.yaml")


def test_the_recipe_identity_leaves_out_no_perturbation():
    recipe = {"name": "p", "sources": [{"name": "panda", "type": "pybullet", "episodes": 1, "params": {}}]}
    assert "perturb" not in parse_recipe(recipe, "r.yaml").sources[0].params


def test_environment_takes_a_factor():
    gym = pytest.importorskip("gymnasium")
    import dataengine.envs  # noqa: F401

    env = gym.make("dataengine/pick_and_place-v0", perturb="distractors", height=16, width=16, points=16)
    env.reset(seed=SEED)
    assert 4 <= _distractors(env.unwrapped.world) <= 6
    env.close()
    with pytest.raises(ValueError, match="unknown perturbation 'fog'"):
        gym.make("dataengine/pick_and_place-v0", perturb="fog")
